"""The level strip under a death map (jax_mario.analysis.levelmap, issue 39): along a stage's demonstration,
through pipes and loops."""

from pathlib import Path

import numpy as np

from jax_mario.analysis import levelmap

DATA = Path(__file__).resolve().parents[1] / "data"  # cached demonstrations: 1-1, 1-2 (through its exit pipe), 1-4


def test_a_stretch_ends_where_x_pos_jumps_as_only_a_pipe_or_loop_moves_mario():
    # 1-2's exit pipe: running to 2,656, into the pipe (x_pos 0), out at 2,872; then a maze's loop back to 1,000
    xs = [2632, 2644, 2656, 0, 0, 2872, 2884, 1000]
    assert levelmap.stretches(xs) == [0, 0, 0, 1, 1, 2, 2, 3]
    assert levelmap.stretches([40, 104, 169]) == [0, 0, 1]  # 64 px is a step's move, 65 a jump
    assert levelmap.stretches([]) == []


def test_a_later_stretch_never_covers_an_earlier_ones_columns():
    screen = lambda value: np.full((2, levelmap.SCREEN_WIDTH, 3), value, np.uint8)  # noqa: E731
    # stretch 0 scrolls from 0 to 100 (its second screen covers its first); stretch 1 is back at 0 (the pipe's
    # inside); stretch 2 is on at 300: only its columns past stretch 0's right edge (356) are pasted
    strip = levelmap.paste([screen(1), screen(2), screen(3), screen(4)], [0, 100, 0, 300], [0, 0, 1, 2])
    assert strip.shape == (2, 300 + 256, 3)
    assert (strip[:, :100] == 1).all() and (strip[:, 100:356] == 2).all() and (strip[:, 356:] == 4).all()


def test_the_path_is_the_stages_demonstration_where_one_is_kept(tmp_path):
    path = levelmap.demo_path(1, 2, DATA)
    assert path[:2] == ("paper", 4) and len(path[2]) == 372  # docs/stages.md's 1-2 row
    assert levelmap.demo_path(4, 4, DATA) is None and levelmap.demo_path(1, 2, None) is None


def test_the_strip_along_a_castles_demonstration_reaches_its_axe():
    strip = levelmap.level_strip(1, 4, path=levelmap.demo_path(1, 4, DATA))
    # 1-4's path ends at the axe, x_pos 2,245: the strip covers it (the old right_only search would take minutes)
    assert strip.shape[0] == 240 and strip.shape[1] >= 2245
    assert (strip[:, -256:].reshape(-1, 3).std(0) > 10).all()  # a real screen at its end, not the empty strip
