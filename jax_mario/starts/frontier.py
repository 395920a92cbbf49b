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

With ``weights="difficulty"`` a cell is instead chosen for the intermediate difficulty of
the episodes started from it (Florensa et al. 2017, "Reverse Curriculum Generation for
Reinforcement Learning": train from starts the agent sometimes, but not always, gets past):

    W(c) = q_c (1 - q_c),   q_c = (won_c + 1) / (tried_c + 2)

where ``tried_c`` counts the ended episodes started from c and ``won_c`` those among them that
got ``reach`` pixels past the cell's state or took the flag. q_c is the Laplace estimate of
the success rate, so an untried cell weighs the most (1/4), and cells the agent always or
never gets past fade alike, without Florensa's hard [0.1, 0.9] window.

With ``weights="failures"`` a cell is chosen for lying just before where episodes from the
level start fail (die or stall), after the Backward Algorithm of Salimans & Chen (2018,
"Learning Montezuma's Revenge from a Single Demonstration"), which Go-Explore's
robustification phase uses: train from the starts where the policy is failing now, so that
the from-start policy learns to chain them. With ``f_j`` the failures of from-start episodes
whose furthest x_pos fell in cell j, each decayed by FAILURE_DECAY at every from-start
episode's end so that the weights follow the walls as the policy passes them,

    W(c) = 1 + sum_j f_j [0 <= j - c <= reach // cell_width]

a failure weighs on the cells up to ``reach`` pixels before it; the 1 keeps every cell
drawable, so the rest of the level stays in the buffer.

A cell keeps the first state that reached it and then survived ``every`` more agent steps
(a state already falling into a pit is not worth returning to). With ``refresh`` = q > 0, a
later save point in an archived cell replaces the cell's state, once it too has survived,
with probability q: the cell then holds a recent state of the policy's own, not the one an
early policy first reached it in, so the restarts before a wall follow the ways the policy
now arrives there (Kakade & Langford 2002: a restart distribution should cover the states the
policy visits; Go-Explore also replaces a cell's state, by a better trajectory to it). Each
replacement is a new version of the cell, so a save state is never mistaken for another.

A cell's state is stored as the action path from the level start: the emulator is
deterministic, so replaying the path returns to the state exactly, in any process, and the
path is plain JSON for checkpoints.
The actors cache each cell's native save state (``MarioEnv.snapshot``), so a return costs
one ``load_state`` (about 30 us); after a resume the cache is empty and the first return to
a cell replays its path. Both ways give the same state, so a resumed run stays exact.

Host-side numpy only; jax_mario.training.build.make_starts composes :class:`FrontierRestarts`, a
:class:`jax_mario.starts.level_start.LevelStart` with an archive.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from jax_mario.config import RESTART_WEIGHTS
from jax_mario.starts.level_start import LevelStart

# Per from-start episode: a failure's weight halves in about 69 of them (some 14,000 agent steps of
# the flag preset, whose episodes average ~100 steps and half start elsewhere), so the weights
# forget a wall soon after the policy passes it.
FAILURE_DECAY = 0.99


def cell_weights(chosen: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """W(c) = 1 / sqrt(1 + chosen_c) + 1 / sqrt(1 + seen_c) (Go-Explore's count-based score)."""
    return 1.0 / np.sqrt(1.0 + np.asarray(chosen, float)) + 1.0 / np.sqrt(1.0 + np.asarray(seen, float))


def difficulty_weights(tried: np.ndarray, won: np.ndarray) -> np.ndarray:
    """W(c) = q_c (1 - q_c), q_c = (won_c + 1) / (tried_c + 2) (Florensa et al. 2017's intermediate
    difficulty, as the Bernoulli variance of a Laplace-smoothed success rate)."""
    q = (np.asarray(won, float) + 1.0) / (np.asarray(tried, float) + 2.0)
    return q * (1.0 - q)


def failure_weights(cells, failed_cells, failures, span: int) -> np.ndarray:
    """W(c) = 1 + sum_j f_j [0 <= j - c <= span] for each cell c of ``cells``, from the failure
    masses f_j in ``failed_cells`` j (Salimans & Chen 2018's "start where it fails", per cell)."""
    gap = np.asarray(failed_cells, int)[None, :] - np.asarray(cells, int)[:, None]
    near = (gap >= 0) & (gap <= span)
    return 1.0 + near.astype(float) @ np.asarray(failures, float).reshape(-1)


@dataclass
class Cell:
    """An archived cell: the action path from the level start to its state, its x_pos, its counts:
    episodes started from it (chosen), save points in it (seen), and of the episodes started
    from it those that ended (tried) and those that got past it (won)."""

    path: list
    x_pos: int
    chosen: int = 0
    seen: int = 0
    tried: int = 0
    won: int = 0
    version: int = 0  # replacements of its state (refresh): part of its save state's key


@dataclass
class Stream:
    """One environment's bookkeeping: how its episode began and the save state it has on offer."""

    start_cell: int | None = None  # the archived cell this episode began from, None for the level start
    start_x: int | None = None  # that state's x_pos (a refresh may replace the cell's meanwhile)
    start_path: list = field(default_factory=list)  # actions from the level start to the episode's start
    pending: list | None = None  # [cell, agent steps into the episode, x_pos]: committed if it survives
    max_x: int = 0  # the furthest x_pos of the episode under way


class Archive:
    """Cells keyed by ``x_pos // cell_width``, each reached once and kept, and the decayed
    failures of from-start episodes by the cell they ended in."""

    def __init__(self, cell_width: int, weights: str = "count", reach: int = 256):
        if cell_width < 1:
            raise ValueError(f"invalid cell width {cell_width}: must be >= 1")
        if weights not in RESTART_WEIGHTS:
            valid = ", ".join(map(repr, RESTART_WEIGHTS))
            raise ValueError(f"unknown cell weights {weights!r}: valid choices are {valid}")
        self.cell_width, self.weights, self.reach = cell_width, weights, reach
        self.cells: dict[int, Cell] = {}
        self.failures: dict[int, float] = {}

    def cell_of(self, x_pos: int) -> int:
        return int(x_pos) // self.cell_width

    def __contains__(self, cell: int) -> bool:
        return cell in self.cells

    def __len__(self) -> int:
        return len(self.cells)

    def add(self, cell: int, path: list, x_pos: int) -> None:
        if cell not in self.cells:
            self.cells[cell] = Cell(list(path), int(x_pos))

    def replace(self, cell: int, path: list, x_pos: int) -> None:
        """An archived cell's state replaced by a later one (a refresh): a new version, the counts kept."""
        c = self.cells[cell]
        c.path, c.x_pos, c.version = list(path), int(x_pos), c.version + 1

    def key(self, cell: int, version: int | None = None):
        """The actors' key of ``cell``'s save state at ``version`` (default: its current one)."""
        version = self.cells[cell].version if version is None else version
        return cell if version == 0 else (cell, version)

    def offer_key(self, cell: int):
        """The key a state offered for ``cell`` is saved under: its next version."""
        return self.key(cell, self.cells[cell].version + 1) if cell in self.cells else cell

    def see(self, cell: int) -> None:
        if cell in self.cells:
            self.cells[cell].seen += 1

    def outcome(self, cell: int, max_x: int, flag: bool, start_x: int | None = None) -> None:
        """Count an ended episode that started from ``cell``: won if it took the flag or got
        the archive's ``reach`` pixels past the state it began from (x_pos ``start_x``; the cell's
        state's when None, as in checkpoints from before the refresh)."""
        c = self.cells[cell]
        c.tried += 1
        c.won += int(flag or max_x >= (c.x_pos if start_x is None else start_x) + self.reach)

    def fail(self, max_x: int, flag: bool) -> None:
        """Count an ended from-start episode: decay every failure, then add one at the cell of
        its furthest x_pos unless it took the flag."""
        self.failures = {j: f * FAILURE_DECAY for j, f in self.failures.items()}
        if not flag:
            j = self.cell_of(max_x)
            self.failures[j] = self.failures.get(j, 0.0) + 1.0

    def probabilities(self) -> tuple[list[int], np.ndarray]:
        """The cells in key order and P(c) for each (module docstring)."""
        keys = sorted(self.cells)
        cells = [self.cells[k] for k in keys]
        if self.weights == "difficulty":
            w = difficulty_weights([c.tried for c in cells], [c.won for c in cells])
        elif self.weights == "failures":
            failed = sorted(self.failures)
            w = failure_weights(keys, failed, [self.failures[j] for j in failed], self.reach // self.cell_width)
        else:
            w = cell_weights([c.chosen for c in cells], [c.seen for c in cells])
        return keys, w / w.sum()

    def choose(self, rng: np.random.Generator) -> int:
        """Draw a cell by P(c) and count the choice."""
        keys, p = self.probabilities()
        cell = keys[int(rng.choice(len(keys), p=p))]
        self.cells[cell].chosen += 1
        return cell

    def state(self) -> dict:
        return {"cell_width": self.cell_width, "cells": [[k, asdict(c)] for k, c in sorted(self.cells.items())],
                "failures": sorted(self.failures.items())}

    def load_state(self, state: dict) -> None:
        if state["cell_width"] != self.cell_width:
            raise ValueError(f"archive cells are {state['cell_width']} px wide, the config's {self.cell_width}")
        self.cells = {int(k): Cell(**c) for k, c in state["cells"]}
        self.failures = {int(j): float(f) for j, f in state.get("failures", [])}  # none in older runs


class FrontierRestarts(LevelStart):
    """The archive, the per-environment save points and the draw of each episode's start."""

    def __init__(self, num_envs: int, prob: float, cell_width: int, every: int, seed: int,
                 weights: str = "count", reach: int = 256, refresh: float = 0.0):
        if not 0 <= prob <= 1:
            raise ValueError(f"invalid restart probability {prob}: must be in [0, 1]")
        if every < 1:
            raise ValueError(f"invalid save-point interval {every}: must be >= 1")
        if reach < 1:
            raise ValueError(f"invalid reach {reach}: must be >= 1")
        if not 0 <= refresh <= 1:
            raise ValueError(f"invalid refresh probability {refresh}: must be in [0, 1]")
        self.prob, self.every, self.refresh = prob, every, refresh
        self.archive = Archive(cell_width, weights, reach)
        self.streams = [Stream() for _ in range(num_envs)]
        # Its own generator, from the run's seed: the starts do not disturb any other draw.
        self.rng = np.random.default_rng([seed, 0x5EED])

    def _pending_cells(self) -> set:
        return {s.pending[0] for s in self.streams if s.pending is not None}

    def after_step(self, actors, i: int, actions: list, x_pos: int, ended: bool, flag: bool = False) -> None:
        """At a save point (every ``every`` steps of an episode): commit the state offered at
        the previous one, which has now survived, and offer this one if its cell is new. At
        the end of an episode that began from a cell, count its outcome there."""
        s = self.streams[i]
        s.max_x = max(s.max_x, int(x_pos))
        if ended:
            if s.pending is not None:  # it did not survive long enough (or the episode was cut)
                actors.forget(i, self.archive.offer_key(s.pending[0]))
                s.pending = None
            if s.start_cell is not None:
                self.archive.outcome(s.start_cell, s.max_x, flag, s.start_x)
            else:
                self.archive.fail(s.max_x, flag)
            return
        t = len(actions)
        if t % self.every:
            return
        if s.pending is not None:
            cell, steps, x = s.pending
            path = s.start_path + list(actions[:steps])
            if cell in self.archive:  # a refresh: the replaced state is no cell's now
                old = self.archive.key(cell)
                self.archive.replace(cell, path, x)
                actors.forget(i, old)
            else:
                self.archive.add(cell, path, x)
            s.pending = None
        cell = self.archive.cell_of(x_pos)
        self.archive.see(cell)
        if cell in self._pending_cells():
            return
        # The refresh's draw only where it applies, so runs without it keep their stream of draws.
        if cell not in self.archive or (self.refresh > 0 and self.rng.random() < self.refresh):
            actors.save(i, self.archive.offer_key(cell))
            s.pending = [cell, t, int(x_pos)]

    def start(self, actors, i: int):
        s = self.streams[i]
        restart = self.rng.random() < self.prob  # drawn at every episode end, so the stream of draws is fixed
        s.max_x = 0
        if not restart or not len(self.archive):
            s.start_cell, s.start_path, s.start_x = None, [], None
            return None
        cell = self.archive.choose(self.rng)
        c = self.archive.cells[cell]
        s.start_cell, s.start_path, s.start_x = cell, list(c.path), c.x_pos
        return actors.restore(i, self.archive.key(cell), s.start_path)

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
