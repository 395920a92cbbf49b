"""The demonstration of a stage: what the search (jax_mario.demo.search) found, replayed, and kept.

:func:`find_demo` searches a stage with the training run's action set, frame skip and reward, and, where the
beam did not reach the end, searches once more with a wider beam from where its furthest line last stood
(jax_mario.demo.widen). A search takes minutes, so :func:`cached_demo` keeps each demonstration as JSON,
keyed by world, stage, action set, frame skip and reward.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from jax_mario.demo.search import MAX_SECONDS, PATIENCE, macros_for, search
from jax_mario.demo.widen import STOPS as WIDEN_STOPS
from jax_mario.demo.widen import WIDE_BEAM, widen
from jax_mario.envs.mario import make_env

FORMAT = 1


class DemoError(RuntimeError):
    """No demonstration to train with (the search did not reach the flag, or the run's pipeline does
    not replay it there); one line."""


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
    depth: int = 0  # the search's depths and why it stopped (Found.stop; "" in caches made before 2026-12-24)
    stop: str = ""
    cells_from: int = 0  # the depth from which it kept a state a cell (Found.cells_from; 0: it never stalled)
    widened_from: int | None = None  # the agent steps replayed before the wider beam's search (None: none ran)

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


def _widened(envs, demo: Demo, max_depth: int, progress, max_seconds: float | None) -> Demo:
    """``demo``, a search that found no path, after the wider search from its furthest line's last stand
    (:func:`jax_mario.demo.widen.widen`): that search's path if it reached the flag or further right, else
    ``demo``'s, with the depths and seconds of both searches and the wider one's stop."""
    began = time.perf_counter()
    wide, kept = widen(envs, macros_for(demo.actions_set), demo.actions, max_depth, max_seconds=max_seconds,
                       progress=progress)  # with its own patience (jax_mario.demo.widen.WIDE_PATIENCE)
    seconds = time.perf_counter() - began
    actions = wide.actions if wide.flag or wide.furthest_x > max(demo.x_pos, default=0) else demo.actions
    xs, rewards, flag = replay(envs[0], actions)
    return replace(demo, actions=actions, x_pos=xs, rewards=rewards, flag=flag, depth=demo.depth + wide.depth,
                   search_seconds=round(demo.search_seconds + seconds, 3), stop=wide.stop, widened_from=kept)


def find_demo(world: int = 1, stage: int = 1, actions: str = "paper", reward: str = "paper", frame_skip: int = 4,
              max_depth: int = 400, progress=None, patience: int | None = PATIENCE,
              max_seconds: float | None = MAX_SECONDS) -> Demo:
    """Search world-stage with the run's action set, frame skip and reward, and once more with a wider beam
    when the first search stalls or dies out (:data:`jax_mario.demo.widen.STOPS`); the path (to the flag, or
    to the furthest state reached) as a :class:`Demo`, whose ``stop`` says why the search ended. The first
    search has ``max_seconds``, and the wider ones together as many."""
    envs = [make_env(world, stage, actions, reward, frame_skip) for _ in range(os.cpu_count() or 1)]
    try:
        start = time.perf_counter()
        found = search(envs, macros_for(actions), max_depth, progress=progress, patience=patience,
                       max_seconds=max_seconds)
        seconds = time.perf_counter() - start
        xs, rewards, flag = replay(envs[0], found.actions)
        demo = Demo(world, stage, actions, frame_skip, reward, found.actions, xs, rewards, flag, round(seconds, 3),
                    depth=found.depth, stop=found.stop, cells_from=found.cells_from)
        if not flag and found.stop in WIDEN_STOPS:
            demo = _widened(envs, demo, max_depth, progress, max_seconds)
    finally:
        for env in envs:
            env.close()
    return demo


def widen_demo(demo: Demo, max_depth: int = 400, progress=None, max_seconds: float | None = MAX_SECONDS) -> Demo:
    """A cached search that found no path and had no wider search, given one now from its kept path (the
    first search is deterministic, so it is not played again)."""
    envs = [make_env(demo.world, demo.stage, demo.actions_set, demo.reward, demo.frame_skip)
            for _ in range(os.cpu_count() or 1)]
    try:
        return _widened(envs, demo, max_depth, progress, max_seconds)
    finally:
        for env in envs:
            env.close()


def demo_summary(demo: Demo) -> str:
    """One line on where a demonstration's search ended, for a log or an error."""
    wider = "" if demo.widened_from is None else f", then a beam of {WIDE_BEAM} from agent step {demo.widened_from}"
    if demo.flag:
        return f"reached the flag in {len(demo)} agent steps ({demo.depth} depths, {demo.search_seconds:.0f} s{wider})"
    why = {"stalled": "stalled: its furthest x_pos stopped growing", "time": "out of time", "depth": "its depth limit",
           "dead end": "every line died"}.get(demo.stop, "stopped")
    if demo.cells_from:
        why += f", a state a cell from depth {demo.cells_from}"
    return (f"found no way to the flag: furthest x_pos {max(demo.x_pos, default=0)} after {demo.depth} depths "
            f"and {demo.search_seconds:.0f} s ({why}{wider})")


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
                frame_skip: int = 4, progress=None, max_seconds: float | None = MAX_SECONDS) -> tuple[Demo, bool]:
    """:func:`find_demo`, made once and kept as JSON in ``cache_dir``; (the demo, whether it was cached). A search
    that found no path is kept too, with where and why it stopped: the stage is not searched again, unless the
    search was cut by its time limit or stalled before it had its second mode (``cells_from`` 0); one kept from
    before the wider search (``widened_from`` None after a stall or a dead end) gets that search alone."""
    path = cache_path(cache_dir, world, stage, actions, frame_skip, reward)
    saved = read_demo(path)
    longer = saved is not None and (max_seconds is None or max_seconds > saved.search_seconds)
    old_stall = saved is not None and saved.stop == "stalled" and not saved.cells_from
    again = (saved is not None and saved.stop == "time" and longer) or old_stall
    unwidened = saved is not None and not saved.flag and saved.stop in WIDEN_STOPS and saved.widened_from is None
    if saved is not None and not again and not unwidened:
        return saved, True
    if saved is not None and not again:
        demo = widen_demo(saved, progress=progress, max_seconds=max_seconds)
    else:
        demo = find_demo(world, stage, actions, reward, frame_skip, progress=progress, max_seconds=max_seconds)
    write_demo(cache_dir, demo)
    return demo, False


def write_demo(cache_dir: Path, demo: Demo) -> Path:
    """Keep ``demo`` in ``cache_dir`` as :func:`read_demo` reads it (without its repairs, which keep a cache of
    their own); the file's path."""
    from jax_mario.storage.files import atomic_write

    path = cache_path(cache_dir, demo.world, demo.stage, demo.actions_set, demo.frame_skip, demo.reward)
    path.parent.mkdir(parents=True, exist_ok=True)
    kept = {k: v for k, v in asdict(demo).items() if k != "repairs"}
    atomic_write(path, json.dumps({"format": FORMAT, **kept}).encode())
    return path
