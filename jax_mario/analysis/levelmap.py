"""A picture of a whole level, to draw where episodes end (the death map) over it.

No level map ships with the game's package, and none may be downloaded, so we make
one: a path through the level (the stage's cached demonstration, jax_mario.demo.cache, where
there is one; else the beam search over macro-actions, jax_mario.demo.search.search) is replayed
on the deterministic emulator and every screen is pasted at its camera position into one strip.
Screens advance with Mario, so the strip shows the level as a player sees it, Mario included.
A path through a pipe jumps in x_pos (1-2's exit pipe: from 2,656 to 0 in the pipe, then 2,872 on
to the flagpole), and a maze's loop sends Mario back over pages he passed: a screen never covers
columns that an earlier stretch of the path (between two such jumps) pasted, so the strip shows
each x_pos as the path first saw it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jax_mario.demo.search import macros_for, search
from jax_mario.envs.mario import make_env

SCREEN_WIDTH = 256


def _camera(info: dict, nes) -> int:
    """Level x of the screen's left edge: Mario's x minus his offset from the screen's edge."""
    return int(info["x_pos"]) - nes._left_x_position


JUMP = 64  # pixels of x_pos in one agent step that only a pipe, a warp or a loop moves Mario (running: ~12)


def stretches(xs: list[int], jump: int = JUMP) -> list[int]:
    """Each x_pos's stretch of the path: a count that grows wherever x_pos jumps by more than ``jump``."""
    out, k = [], 0
    for t, x in enumerate(xs):
        k += t > 0 and abs(x - xs[t - 1]) > jump
        out.append(k)
    return out


def paste(screens, cameras: list[int], stretch: list[int]) -> np.ndarray:
    """One strip of ``screens`` (an iterable of equal (height, 256, 3) arrays in the path's order) at the level x
    of their left edges, ``cameras``: a later screen covers the columns of its own stretch (:func:`stretches`) and
    those no screen pasted yet, never an earlier stretch's."""
    strip, owner = None, np.full(max(cameras) + SCREEN_WIDTH, -1)  # the stretch that first pasted each column
    for screen, camera, k in zip(screens, cameras, stretch):
        if strip is None:
            strip = np.zeros((screen.shape[0], owner.size, 3), np.uint8)
        cols = np.arange(camera, camera + SCREEN_WIDTH)
        mine = (owner[cols] == -1) | (owner[cols] == k)
        strip[:, cols[mine]] = screen[:, mine]
        owner[cols[mine]] = k
    return strip


def _replay(env, actions: list[int]):
    """Yield MarioEnv's info after the reset and after each of ``actions``, to the episode's end."""
    _, info = env.reset()
    yield info
    for a in actions:
        _, _, terminated, truncated, info = env.step(int(a))
        yield info
        if terminated or truncated:
            return


def level_strip(world: int = 1, stage: int = 1, max_depth: int = 400, progress=None,
                path: tuple[str, int, list[int]] | None = None) -> np.ndarray:
    """An RGB strip (240, width, 3) of world-stage (each x_pos as the path first saw it), as far as ``path`` (action
    set, frame skip, agent actions from the level start) goes, or without one as far as a search of the
    right_only actions gets (the flag on 1-1)."""
    if path is None:
        env = make_env(world, stage, actions="right_only")
        actions = search(env, macros_for("right_only"), max_depth, progress=progress).actions
    else:
        env = make_env(world, stage, actions=path[0], frame_skip=path[1])
        actions = list(path[2])
    try:  # two replays: the first finds each screen's place, the second pastes the screens as they come
        seen = [(int(info["x_pos"]), max(_camera(info, env.nes), 0)) for info in _replay(env, actions)]
        screens = (env.nes.observation("rgb_array_contiguous") for _ in _replay(env, actions))
        strip = paste(screens, [c for _, c in seen], stretches([x for x, _ in seen]))
    finally:
        env.close()
    return strip


def demo_path(world: int, stage: int, demo_dir: Path | None) -> tuple[str, int, list[int]] | None:
    """The path of world-stage's demonstration kept in ``demo_dir`` (jax_mario.demo.cache, the paper's action
    set, frame skip 4 and reward), as :func:`level_strip` takes it; None if there is none."""
    from jax_mario.demo.cache import cache_path, read_demo

    demo = read_demo(cache_path(demo_dir, world, stage, "paper", 4, "paper")) if demo_dir else None
    return (demo.actions_set, demo.frame_skip, demo.actions) if demo and demo.actions else None


def cached_level_strip(world: int, stage: int, cache_dir: Path, progress=None,
                       demo_dir: Path | None = None) -> np.ndarray:
    """:func:`level_strip`, made once and kept as a PNG in ``cache_dir``, along the stage's demonstration in
    ``demo_dir`` where there is one (:func:`demo_path`)."""
    import imageio.v3 as iio

    path = Path(cache_dir) / f"level-{world}-{stage}.png"
    if path.exists():
        return iio.imread(path)
    strip = level_strip(world, stage, progress=progress, path=demo_path(world, stage, demo_dir))
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, strip)
    return strip
