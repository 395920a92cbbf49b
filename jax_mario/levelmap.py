"""A picture of a whole level, to draw where episodes end (the death map) over it.

No level map ships with the game's package, and none may be downloaded, so we make
one: a beam search over macro-actions on the deterministic emulator with save states
plays the level to its end, and replaying the path it found, every screen is pasted at
its camera position into one strip. Screens
advance with Mario, so the strip shows the level as a player sees it, Mario included.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jax_mario.env import make_env

# Macro-actions of the right_only set, (action, agent steps held): wait (NOOP), run (right+B),
# run-jumps of three heights (right+A+B), a walking jump (right+A).
MACROS = ((0, 3), (3, 2), (4, 2), (4, 5), (4, 9), (2, 6))
BEAM = 24  # states kept at each depth of the search
SCREEN_WIDTH = 256


def _camera(info: dict, nes) -> int:
    """Level x of the screen's left edge: Mario's x minus his offset from the screen's edge."""
    return int(info["x_pos"]) - nes._left_x_position


def _play(env, state, macro) -> tuple[dict | None, object]:
    """Play one macro from ``state``; return the last info (None if Mario died) and the new state."""
    env.nes.load_state(state)
    env._done = False  # the wrapper's episode flag: the emulator state was just replaced
    action, hold = macro
    for _ in range(hold):
        _, _, terminated, _, info = env.step(action)
        if info["flag_get"]:
            return info, None
        if terminated:
            return None, None
    return info, env.nes.dump_state()


def search_level(env, max_depth: int = 400, progress=None) -> list[int]:
    """A beam search over macro-actions to the flag, or as far as it gets; returns the agent actions.

    At each depth every kept state tries every macro; states where Mario died are
    dropped, the rest are deduplicated by position and the ``BEAM`` furthest right are
    kept. The emulator is deterministic, so the action list replays the path exactly.
    """
    _, info = env.reset()
    beam = [(int(info["x_pos"]), env.nes.dump_state(), [])]
    best = beam[0]
    for depth in range(max_depth):
        children = {}
        for _, state, actions in beam:
            for macro in MACROS:
                info, after = _play(env, state, macro)
                if info is None:
                    continue
                path = actions + [macro[0]] * macro[1]
                if after is None:  # the flag
                    return path
                key = (int(info["x_pos"]) // 8, int(info["y_pos"]) // 16)
                if key not in children:
                    children[key] = (int(info["x_pos"]), after, path)
        if not children:
            break
        beam = sorted(children.values(), key=lambda c: c[0], reverse=True)[:BEAM]
        best = max(best, beam[0], key=lambda c: c[0])
        if progress is not None and depth % 20 == 0:
            progress(f"level search: depth {depth}, x_pos {beam[0][0]}")
    return best[2]


def level_strip(world: int = 1, stage: int = 1, max_depth: int = 400, progress=None) -> np.ndarray:
    """An RGB strip (240, width, 3) of world-stage, as far as :func:`search_level` gets (the flag on 1-1)."""
    env = make_env(world, stage, actions="right_only")
    actions = search_level(env, max_depth, progress)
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
