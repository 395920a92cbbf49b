"""Repaired demonstrations: the search, as an expert, corrects one wrong action (``--demo-repairs K``).

The demo preset's agent learns the demonstration's timing, not the game: one wrong action off
its greedy path loses the episode a third of the time, mostly a hundred agent steps later, when
Mario meets the later enemies at another phase in states the network has hardly seen
(docs/results.md, the perturbation probe). DAgger (Ross, Gordon & Bagnell 2011, "A Reduction of
Imitation Learning and Structured Prediction to No-Regret Online Learning") cures such
compounding errors by asking the expert what to do in the states a learner reaches off the
expert's path. The expert here is the beam search on save states (jax_mario.demo.search), asked before
training: at K steps spread evenly along the demonstration one action other than the
demonstration's is played, and the search finds a way from there to the flag. Each repair's
transitions after the wrong action join the demonstration's store (the wrong action itself is
not demonstrated), so DQfD's margin loss makes the search's recoveries greedy one step off the
path. Go-Explore's robustification (Ecoffet et al. 2021) learns from several demonstrations too.

A repair is a path from the level start, so it replays exactly, like the demonstration; the
repairs are cached as JSON beside it, keyed by the demonstration and K. Host-side: no JAX.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from jax_mario.demo.cache import Demo, cache_path
from jax_mario.demo.search import macros_for, search
from jax_mario.envs.mario import make_env

FORMAT = 1
SEED = 0  # the wrong actions' draws: one set of repairs for every run's seed, like the demonstration


@dataclass(frozen=True)
class Repair:
    """One correction: the demonstration to step ``at``, ``wrong`` instead of its action there, then
    the search's way on; ``actions`` is the whole path from the level start."""

    at: int
    wrong: int
    actions: list
    flag: bool
    search_seconds: float

    @property
    def shown_from(self) -> int:
        """The first step of ``actions`` the store keeps: the one after the wrong action."""
        return self.at + 1


def repair_points(length: int, count: int) -> list[int]:
    """``count`` steps spread evenly over a demonstration of ``length`` steps, ends excluded:
    round((k + 1) length / (count + 1)) for k < count, without repeats."""
    return sorted({int(round((k + 1) * length / (count + 1))) for k in range(count)} - {length})


def wrong_action(shown: int, n_actions: int, rng: np.random.Generator) -> int:
    """An action other than the demonstration's ``shown``, uniformly among the other n - 1."""
    a = int(rng.integers(n_actions - 1))
    return a + (a >= shown)


def find_repairs(demo: Demo, points: list[int], seed: int, beam: int = 24, max_depth: int = 400,
                 progress=None) -> list[Repair]:
    """A repair at each of ``points`` (steps of ``demo``): its wrong action drawn from
    np.random.default_rng(seed) in order, and the search from the state after it to the flag.
    A repair whose search finds no way on (the wrong action was fatal, or the beam lost every
    line) is kept with flag False; the store leaves it out."""
    rng = np.random.default_rng(seed)
    envs = [make_env(demo.world, demo.stage, demo.actions_set, demo.reward, demo.frame_skip)
            for _ in range(os.cpu_count() or 1)]
    n_actions, macros = envs[0].action_space.n, macros_for(demo.actions_set)
    repairs = []
    try:
        for at in points:
            wrong = wrong_action(int(demo.actions[at]), n_actions, rng)
            start = time.perf_counter()
            path, flag, *_ = search(envs, macros, max_depth, beam,
                                    start=list(demo.actions[:at]) + [wrong])
            repairs.append(Repair(at, wrong, path, flag, round(time.perf_counter() - start, 3)))
            if progress is not None:
                progress(f"repair at step {at} of {len(demo)}: {'flag' if flag else 'no way on'} in "
                         f"{len(path) - at - 1} steps, {repairs[-1].search_seconds:.0f} s")
    finally:
        for env in envs:
            env.close()
    return repairs


def repairs_path(cache_dir: Path, demo: Demo, count: int) -> Path:
    """Beside the demonstration's cache file: ``...-repairs{count}.json``."""
    base = cache_path(cache_dir, demo.world, demo.stage, demo.actions_set, demo.frame_skip, demo.reward)
    return base.with_name(f"{base.stem}-repairs{count}.json")


def read_cached(path: Path, demo: Demo, seed: int = SEED) -> list[Repair] | None:
    """The repairs kept at ``path``; None if there are none, or they were made from another
    demonstration, with other draws or in another format."""
    if not Path(path).exists():
        return None
    saved = json.loads(Path(path).read_text())
    if saved.get("format") != FORMAT or saved.get("demo") != list(demo.actions) or saved.get("seed") != seed:
        return None
    return [Repair(**r) for r in saved["repairs"]]


def cached_repairs(cache_dir: Path, demo: Demo, count: int, seed: int = SEED, progress=None) -> tuple[list, bool]:
    """:func:`find_repairs` at :func:`repair_points` of ``demo``, made once and kept as JSON;
    (the repairs, whether they were cached). A cache made from another demonstration is remade."""
    path = repairs_path(cache_dir, demo, count)
    saved = read_cached(path, demo, seed)
    if saved is not None:
        return saved, True
    repairs = find_repairs(demo, repair_points(len(demo), count), seed, progress=progress)
    from jax_mario.storage.files import atomic_write

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps({"format": FORMAT, "demo": list(demo.actions), "seed": seed,
                                   "repairs": [asdict(r) for r in repairs]}).encode())
    return repairs, False
