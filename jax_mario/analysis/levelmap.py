"""A picture of a whole level, to draw where episodes end (the death map) over it.

No level map ships with the game's package, and none may be downloaded, so we make
one: the demonstration's beam search over macro-actions on the deterministic emulator
with save states (jax_mario.demo.search.search) plays the level to its end, and replaying the
path it found, every screen is pasted at its camera position into one strip. Screens
advance with Mario, so the strip shows the level as a player sees it, Mario included.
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


def level_strip(world: int = 1, stage: int = 1, max_depth: int = 400, progress=None) -> np.ndarray:
    """An RGB strip (240, width, 3) of world-stage, as far as the search gets (the flag on 1-1)."""
    env = make_env(world, stage, actions="right_only")
    actions = search(env, macros_for("right_only"), max_depth, progress=progress).actions
    strip = np.zeros((240, 4096 + 2 * SCREEN_WIDTH, 3), np.uint8)
    _, info = env.reset()
    right_edge = 0
    for a in [None, *actions]:
        if a is not None:
            _, _, terminated, _, info = env.step(a)
        camera = _camera(info, env.nes)
        if camera + SCREEN_WIDTH > strip.shape[1]:
            break
        strip[:, camera:camera + SCREEN_WIDTH] = env.nes.observation("rgb_array_contiguous")
        right_edge = max(right_edge, camera + SCREEN_WIDTH)
        if a is not None and terminated:
            break
    env.close()
    return strip[:, :right_edge]


def cached_level_strip(world: int, stage: int, cache_dir: Path, progress=None) -> np.ndarray:
    """:func:`level_strip`, made once and kept as a PNG in ``cache_dir``."""
    import imageio.v3 as iio

    path = Path(cache_dir) / f"level-{world}-{stage}.png"
    if path.exists():
        return iio.imread(path)
    strip = level_strip(world, stage, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, strip)
    return strip
