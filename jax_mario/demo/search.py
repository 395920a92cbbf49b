"""The demonstration: a path from the level start to the flag, found by search, not by a player.

Go-Explore's first phase (Ecoffet et al. 2019, 2021) explores a deterministic emulator with
save states until a path exists; its second phase robustifies that path into a policy. Here
the first phase is a beam search over macro-actions (an action held for a few agent steps):
at each depth every kept state tries every macro, states where Mario died are dropped, the
rest are deduplicated by position and the ``beam`` furthest right are kept. The search runs
on the training run's own environment (action set, frame skip, reward), through its save
states (``MarioEnv.snapshot``), so the path it returns is a list of the run's agent actions
that replays exactly from the level start. The level strip of the death map
(jax_mario.analysis.levelmap) is drawn along the same search.

A search takes minutes, so :func:`cached_demo` keeps each demonstration as JSON, keyed by
world, stage, action set, frame skip and reward.
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from jax_mario.envs.actions import ACTION_SETS
from jax_mario.envs.mario import make_env

# (buttons, agent steps held): wait, run, walk, run-jumps of three heights, a walking jump. A set
# without one of these buttons combinations (the paper's has no right+B) searches without that macro.
MACROS = ((("NOOP",), 3), (("right", "B"), 2), (("right",), 2), (("right", "A", "B"), 2),
          (("right", "A", "B"), 5), (("right", "A", "B"), 9), (("right", "A"), 6))
BEAM = 24  # states kept at each depth of the search
FORMAT = 1


class DemoError(RuntimeError):
    """No demonstration to train with (the search did not reach the flag, or the run's pipeline does
    not replay it there); one line."""


def macros_for(action_set: str) -> list[tuple[int, int]]:
    """:data:`MACROS` as (action index, steps held) of ``action_set``, those whose buttons it has."""
    index = {frozenset(buttons): i for i, buttons in enumerate(ACTION_SETS[action_set])}
    return [(index[frozenset(buttons)], hold) for buttons, hold in MACROS if frozenset(buttons) in index]


def _play(env, snapshot, macro) -> tuple[dict | None, object, int]:
    """Play one macro from ``snapshot``: the last info (None if Mario died), the new state (None at
    the flag) and the agent steps played (fewer than held when the flag came first)."""
    env.restore(snapshot)
    action, hold = macro
    for t in range(hold):
        _, _, terminated, truncated, info = env.step(action)
        if info["flag_get"]:
            return info, None, t + 1
        if terminated or truncated:
            return None, None, t + 1
    return info, env.snapshot(), hold


def _expand(env, states: list, macros: list[tuple[int, int]]) -> list[list]:
    """Every macro from every state, on one environment: for each state, each macro's ``_play``."""
    return [[_play(env, state, macro) for macro in macros] for _, state, _ in states]


def search(envs, macros: list[tuple[int, int]], max_depth: int = 400, beam: int = BEAM,
           progress=None, start: list[int] | None = None) -> tuple[list[int], bool]:
    """A beam search over ``macros`` from the level start (or from the state after the agent
    actions ``start``, which the path returned begins with) to the flag, or as far as it gets.

    Returns the agent actions and whether they reach the flag. ``envs`` is one environment or
    several of the same level, which expand the beam's states in threads (nes-py releases the
    GIL while it emulates); their results are merged in the beam's order, so any number of
    them gives the same path. They must not truncate episodes (stall_steps None): a wait
    would end the search's episodes. Deterministic: the same level and macros give the same path.
    """
    envs = envs if isinstance(envs, (list, tuple)) else [envs]
    _, info = envs[0].reset()
    for a in start or ():
        _, _, terminated, truncated, info = envs[0].step(int(a))
        if terminated or truncated:  # the start itself ends the episode: at the flag, or no way on
            return list(start), bool(info["flag_get"])
    frontier = [(int(info["x_pos"]), envs[0].snapshot(), list(start or ()))]
    best = frontier[0]
    with ThreadPoolExecutor(max_workers=len(envs)) as pool:
        for depth in range(max_depth):
            parts = [frontier[i::len(envs)] for i in range(len(envs))]
            played = list(pool.map(_expand, envs, parts, [macros] * len(envs)))
            children = {}
            for k, (_, _, actions) in enumerate(frontier):  # the beam's order, whichever thread played it
                for macro, (info, after, steps) in zip(macros, played[k % len(envs)][k // len(envs)]):
                    if info is None:
                        continue
                    path = actions + [macro[0]] * steps
                    if after is None:
                        return path, True
                    key = (int(info["x_pos"]) // 8, int(info["y_pos"]) // 16)
                    if key not in children:
                        children[key] = (int(info["x_pos"]), after, path)
            if not children:
                break
            frontier = sorted(children.values(), key=lambda c: c[0], reverse=True)[:beam]
            best = max(best, frontier[0], key=lambda c: c[0])
            if progress is not None and depth % 20 == 0:
                progress(f"search: depth {depth}, x_pos {frontier[0][0]}")
    return best[2], False


@dataclass(frozen=True)
class Demo:
    """A demonstration: the agent actions from the level start, and the x_pos and reward after each."""

    world: int
    stage: int
    actions_set: str
    frame_skip: int
    reward: str
    actions: list
    x_pos: list
    rewards: list
    flag: bool
    search_seconds: float
    repairs: tuple = ()  # jax_mario.demo.repairs.Repair, with --demo-repairs (kept in a cache of their own)

    def __len__(self) -> int:
        return len(self.actions)


def replay(env, actions: list[int]) -> tuple[list[int], list[float], bool]:
    """Play ``actions`` from the level start: the x_pos and reward after each, and whether the last
    step reached the flag. ValueError if the episode ends before the last action."""
    env.reset()
    xs, rewards, flag = [], [], False
    for t, a in enumerate(actions):
        _, r, terminated, truncated, info = env.step(int(a))
        xs.append(int(info["x_pos"]))
        rewards.append(float(r))
        flag = bool(info["flag_get"])
        if (terminated or truncated) and t != len(actions) - 1:
            raise ValueError(f"the demonstration's episode ended at step {t + 1} of {len(actions)}")
    return xs, rewards, flag


def find_demo(world: int = 1, stage: int = 1, actions: str = "paper", reward: str = "paper", frame_skip: int = 4,
              max_depth: int = 400, progress=None) -> Demo:
    """Search world-stage with the run's action set, frame skip and reward; the path as a :class:`Demo`."""
    envs = [make_env(world, stage, actions, reward, frame_skip) for _ in range(os.cpu_count() or 1)]
    try:
        start = time.perf_counter()
        path, _ = search(envs, macros_for(actions), max_depth, progress=progress)
        seconds = time.perf_counter() - start
        xs, rewards, flag = replay(envs[0], path)
    finally:
        for env in envs:
            env.close()
    return Demo(world, stage, actions, frame_skip, reward, path, xs, rewards, flag, round(seconds, 3))


def cache_path(cache_dir: Path, world: int, stage: int, actions: str, frame_skip: int, reward: str) -> Path:
    return Path(cache_dir) / f"demo-{world}-{stage}-{actions}-skip{frame_skip}-{reward}.json"


def read_demo(path: Path) -> Demo | None:
    """The demonstration kept at ``path`` by :func:`cached_demo`; None if there is none (or of another format)."""
    path = Path(path)
    if not path.exists():
        return None
    saved = json.loads(path.read_text())
    return Demo(**saved) if saved.pop("format", None) == FORMAT else None


def cached_demo(cache_dir: Path, world: int = 1, stage: int = 1, actions: str = "paper", reward: str = "paper",
                frame_skip: int = 4, progress=None) -> tuple[Demo, bool]:
    """:func:`find_demo`, made once and kept as JSON in ``cache_dir``; (the demo, whether it was cached)."""
    path = cache_path(cache_dir, world, stage, actions, frame_skip, reward)
    saved = read_demo(path)
    if saved is not None:
        return saved, True
    demo = find_demo(world, stage, actions, reward, frame_skip, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    from jax_mario.storage.files import atomic_write

    kept = {k: v for k, v in asdict(demo).items() if k != "repairs"}  # repairs keep a cache of their own
    atomic_write(path, json.dumps({"format": FORMAT, **kept}).encode())
    return demo, False
