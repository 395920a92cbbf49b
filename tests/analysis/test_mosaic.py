"""The mosaic of cleared stages: evenly spaced frames, tiled with gaps, read from real GIF files."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest

from jax_mario.analysis.mosaic import pick, tile
from jax_mario.cli.plot import plot_main


def test_pick_spreads_the_frames_from_the_first_to_the_last():
    assert pick(10, 4) == [0, 3, 6, 9]
    assert pick(5, 5) == [0, 1, 2, 3, 4]
    assert pick(7, 1) == [6]  # one frame: the last, at the flag
    with pytest.raises(ValueError):
        pick(0, 3)


def test_tile_puts_rows_of_frames_with_black_gaps_and_pads_a_short_row():
    a, b, c = (np.full((2, 3, 3), v, np.uint8) for v in (10, 20, 30))
    image = tile([[a, b], [c]], gap=1)
    assert image.shape == (5, 7, 3)  # 2 rows of 2 px + 1 gap; 2 columns of 3 px + 1 gap
    assert (image[0:2, 0:3] == 10).all() and (image[0:2, 4:7] == 20).all() and (image[3:5, 0:3] == 30).all()
    assert (image[2] == 0).all() and (image[:, 3] == 0).all() and (image[3:5, 4:7] == 0).all()


def _gif(path, levels):
    """A GIF of 240x256 frames, each one gray level, played as evaluate.py's recordings are."""
    with imageio.get_writer(path, mode="I", duration=50, loop=0) as writer:
        for v in levels:
            writer.append_data(np.full((240, 256, 3), v, np.uint8))


def test_the_mosaic_of_two_recordings_is_a_row_each_of_their_spaced_frames(tmp_path, capsys):
    _gif(tmp_path / "1-2.gif", [0, 40, 80, 120, 160, 200, 240])
    _gif(tmp_path / "1-3.gif", [250, 200, 150])
    out = tmp_path / "mosaic.png"
    assert plot_main([str(tmp_path / "1-2.gif"), str(tmp_path / "1-3.gif"), "--mosaic", "--frames", "3",
                      "-o", str(out)]) == 0
    assert "2 rows of 3 frames, 388x242 pixels" in capsys.readouterr().out
    image = imageio.imread(out)
    assert image.shape[:2] == (242, 388)  # frames of 120x128 (half size), 2-px gaps
    centre = lambda i, j: int(image[i * 122 + 60, j * 130 + 64, 0])  # noqa: E731
    # 1-2: frames 0, 3, 6 of 7; 1-3: 0, 1, 2 of 3 (GIF palettes keep a gray level within a step or two)
    assert [centre(0, j) for j in range(3)] == pytest.approx([0, 120, 240], abs=2)
    assert [centre(1, j) for j in range(3)] == pytest.approx([250, 200, 150], abs=2)
    # the label, in a black box in the corner of each row's first frame only
    assert image[122 + 1, 1, 0] == 0 and abs(int(image[122 + 1, 130 + 1, 0]) - 200) <= 2


def test_the_mosaic_names_a_missing_recording_in_one_line(tmp_path, capsys):
    assert plot_main([str(tmp_path / "4-4.gif"), "--mosaic", "-o", str(tmp_path / "m.png")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "4-4.gif: no such recording" in err
    assert not (tmp_path / "m.png").exists()
