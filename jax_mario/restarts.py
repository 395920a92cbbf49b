"""Frontier restarts: Go-Explore's "return, then explore" on the deterministic emulator.

Ecoffet et al. (2019, 2021, "First return, then explore") keep an archive of cells of
the state space, each with a way to return to it, and start exploration from cells
chosen with count-based weights. Here, while training, every ``every`` agent steps an
episode offers its state to an archive keyed by the cell ``x_pos // cell_width``; at
an episode's end the next episode starts, with probability ``prob``, from an archived
cell instead of the level start. A cell is chosen with probability

    P(c) = W(c) / sum_c' W(c'),   W(c) = 1 / sqrt(1 + chosen_c) + 1 / sqrt(1 + seen_c)

where ``chosen_c`` counts the episodes started from c and ``seen_c`` the save points that
fell in c. Cells the agent rarely reaches (the frontier) and rarely starts from weigh most,
as in Go-Explore's count-based selection (its "times chosen" and "times seen" terms).

A cell keeps the first state that reached it and then survived ``every`` more agent steps
(a state already falling into a pit is not worth returning to). It is stored as the
action path from the level start: the emulator is deterministic, so replaying the path
returns to the state exactly, in any process, and the path is plain JSON for checkpoints.
The actors cache each cell's native save state (``MarioEnv.snapshot``), so a return costs
one ``load_state`` (about 30 us); after a resume the cache is empty and the first return to
a cell replays its path. Both ways give the same state, so a resumed run stays exact.

Host-side numpy only; the Trainer composes :class:`FrontierRestarts` or :class:`NoRestarts`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

KINDS = ("none", "frontier")


def cell_weights(chosen: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """W(c) = 1 / sqrt(1 + chosen_c) + 1 / sqrt(1 + seen_c) (Go-Explore's count-based score)."""
    return 1.0 / np.sqrt(1.0 + np.asarray(chosen, float)) + 1.0 / np.sqrt(1.0 + np.asarray(seen, float))


@dataclass
class Cell:
    """An archived cell: the action path from the level start to its state, its x_pos, its counts."""

    path: list
    x_pos: int
    chosen: int = 0
    seen: int = 0


@dataclass
class Stream:
    """One environment's bookkeeping: how its episode began and the save state it has on offer."""

    start_cell: int | None = None  # the archived cell this episode began from, None for the level start
    start_path: list = field(default_factory=list)  # actions from the level start to the episode's start
    pending: list | None = None  # [cell, agent steps into the episode, x_pos]: committed if it survives


class Archive:
    """Cells keyed by ``x_pos // cell_width``, each reached once and kept."""

    def __init__(self, cell_width: int):
        if cell_width < 1:
            raise ValueError(f"invalid cell width {cell_width}: must be >= 1")
        self.cell_width = cell_width
        self.cells: dict[int, Cell] = {}

    def cell_of(self, x_pos: int) -> int:
        return int(x_pos) // self.cell_width

    def __contains__(self, cell: int) -> bool:
        return cell in self.cells

    def __len__(self) -> int:
        return len(self.cells)

    def add(self, cell: int, path: list, x_pos: int) -> None:
        if cell not in self.cells:
            self.cells[cell] = Cell(list(path), int(x_pos))

    def see(self, cell: int) -> None:
        if cell in self.cells:
            self.cells[cell].seen += 1

    def probabilities(self) -> tuple[list[int], np.ndarray]:
        """The cells in key order and P(c) for each (module docstring)."""
        keys = sorted(self.cells)
        w = cell_weights([self.cells[k].chosen for k in keys], [self.cells[k].seen for k in keys])
        return keys, w / w.sum()

    def choose(self, rng: np.random.Generator) -> int:
        """Draw a cell by P(c) and count the choice."""
        keys, p = self.probabilities()
        cell = keys[int(rng.choice(len(keys), p=p))]
        self.cells[cell].chosen += 1
        return cell

    def state(self) -> dict:
        return {"cell_width": self.cell_width, "cells": [[k, asdict(c)] for k, c in sorted(self.cells.items())]}

    def load_state(self, state: dict) -> None:
        if state["cell_width"] != self.cell_width:
            raise ValueError(f"archive cells are {state['cell_width']} px wide, the config's {self.cell_width}")
        self.cells = {int(k): Cell(**c) for k, c in state["cells"]}


class NoRestarts:
    """Every episode starts at the level start (the paper)."""

    def after_step(self, actors, i: int, actions: list, x_pos: int, ended: bool) -> None:
        pass

    def start(self, actors, i: int):
        """``(obs, info)`` of the archived state the next episode of environment i starts from,
        or None for the level start (the actors reset it already)."""
        return None

    def path(self, i: int) -> list:
        """Actions from the level start to the start of environment i's episode under way."""
        return []

    def state(self) -> dict:
        return {}

    def load_state(self, state: dict) -> None:
        pass


class FrontierRestarts(NoRestarts):
    """The archive, the per-environment save points and the draw of each episode's start."""

    def __init__(self, num_envs: int, prob: float, cell_width: int, every: int, seed: int):
        if not 0 <= prob <= 1:
            raise ValueError(f"invalid restart probability {prob}: must be in [0, 1]")
        if every < 1:
            raise ValueError(f"invalid save-point interval {every}: must be >= 1")
        self.prob, self.every = prob, every
        self.archive = Archive(cell_width)
        self.streams = [Stream() for _ in range(num_envs)]
        # Its own generator, from the run's seed: the starts do not disturb any other draw.
        self.rng = np.random.default_rng([seed, 0x5EED])

    def _pending_cells(self) -> set:
        return {s.pending[0] for s in self.streams if s.pending is not None}

    def after_step(self, actors, i: int, actions: list, x_pos: int, ended: bool) -> None:
        """At a save point (every ``every`` steps of an episode): commit the state offered at
        the previous one, which has now survived, and offer this one if its cell is new."""
        s = self.streams[i]
        if ended:
            if s.pending is not None:  # it did not survive long enough (or the episode was cut)
                actors.forget(i, s.pending[0])
                s.pending = None
            return
        t = len(actions)
        if t % self.every:
            return
        if s.pending is not None:
            cell, steps, x = s.pending
            self.archive.add(cell, s.start_path + list(actions[:steps]), x)
            s.pending = None
        cell = self.archive.cell_of(x_pos)
        self.archive.see(cell)
        if cell not in self.archive and cell not in self._pending_cells():
            actors.save(i, cell)
            s.pending = [cell, t, int(x_pos)]

    def start(self, actors, i: int):
        s = self.streams[i]
        restart = self.rng.random() < self.prob  # drawn at every episode end, so the stream of draws is fixed
        if not restart or not len(self.archive):
            s.start_cell, s.start_path = None, []
            return None
        cell = self.archive.choose(self.rng)
        s.start_cell, s.start_path = cell, list(self.archive.cells[cell].path)
        return actors.restore(i, cell, s.start_path)

    def path(self, i: int) -> list:
        return list(self.streams[i].start_path)

    def state(self) -> dict:
        return {"archive": self.archive.state(), "streams": [asdict(s) for s in self.streams],
                "rng": self.rng.bit_generator.state}

    def load_state(self, state: dict) -> None:
        if len(state["streams"]) != len(self.streams):
            raise ValueError(f"holds {len(state['streams'])} environments' restarts, the config {len(self.streams)}")
        self.archive.load_state(state["archive"])
        self.streams = [Stream(**s) for s in state["streams"]]
        self.rng.bit_generator.state = state["rng"]


def make_restarts(kind: str, num_envs: int, prob: float, cell_width: int, every: int, seed: int):
    """The restarts a config names: ``none`` (the level start) or ``frontier``."""
    if kind not in KINDS:
        raise ValueError(f"unknown restarts {kind!r}: valid choices are {', '.join(map(repr, KINDS))}")
    if kind == "none":
        return NoRestarts()
    return FrontierRestarts(num_envs, prob, cell_width, every, seed)
