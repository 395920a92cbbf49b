"""The mosaic of cleared stages (issue 39): one row a stage, frames of its greedy clear left to right.

Each row is ``count`` frames evenly spaced through a recording (``bin/evaluate.py --episodes 1
--epsilon 0 --record W-S.gif``), from the level start to the last frame at the flag or axe, with
the stage its file names in its corner, so that one image shows what each agent passes on its way.
Host-side numpy and OpenCV only.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

SCALE = 0.5  # a 256x240 NES frame becomes 128x120: four frames a row stay under 520 pixels wide
GAP = 2  # black pixels between frames and rows


def pick(frames: int, count: int) -> list[int]:
    """``count`` indices spread evenly over ``frames`` frames, the first and the last included."""
    if frames < 1 or count < 1:
        raise ValueError(f"cannot pick {count} of {frames} frames")
    if count == 1:
        return [frames - 1]
    return [round(i * (frames - 1) / (count - 1)) for i in range(count)]


def tile(rows: list[list[np.ndarray]], gap: int = GAP) -> np.ndarray:
    """Rows of equal-sized RGB frames as one image, ``gap`` black pixels between frames and between rows;
    a shorter row is padded with black frames."""
    height, width, _ = rows[0][0].shape
    columns = max(len(r) for r in rows)
    out = np.zeros((len(rows) * (height + gap) - gap, columns * (width + gap) - gap, 3), np.uint8)
    for i, row in enumerate(rows):
        for j, frame in enumerate(row):
            out[i * (height + gap):i * (height + gap) + height, j * (width + gap):j * (width + gap) + width] = frame
    return out


def _label(frame: np.ndarray, text: str) -> np.ndarray:
    """The frame with ``text`` in white on a black box in its top-left corner."""
    frame = frame.copy()
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
    cv2.rectangle(frame, (0, 0), (w + 4, h + base + 4), (0, 0, 0), -1)
    cv2.putText(frame, text, (2, h + 2), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return frame


def read_row(recording: Path, count: int, scale: float = SCALE) -> list[np.ndarray]:
    """``count`` frames of a GIF or MP4 (:func:`pick`), RGB, scaled by ``scale``, the first labelled with the
    stage it names (``stage-1-3-greedy.gif``: 1-3) or else its stem. ValueError naming the file when it cannot be read."""
    import imageio.v3 as iio

    try:
        frames = iio.imread(recording, index=None)
    except (OSError, ValueError) as e:
        raise ValueError(f"{recording}: not a readable recording ({e})") from None
    frames = frames[..., :3] if frames.ndim == 4 else np.repeat(frames[..., None], 3, axis=-1)
    row = [cv2.resize(np.ascontiguousarray(frames[i]), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
           for i in pick(len(frames), count)]
    stage = re.search(r"\d-\d", Path(recording).stem)
    row[0] = _label(row[0], stage.group() if stage else Path(recording).stem)
    return row


def mosaic(recordings: list[Path], out: Path, count: int = 4, scale: float = SCALE) -> tuple[int, int]:
    """Write the mosaic of ``recordings`` (a row each, in order) to ``out`` (.png); its (height, width)."""
    image = tile([read_row(Path(r), count, scale) for r in recordings])
    if not cv2.imwrite(str(out), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise ValueError(f"cannot write {out}")
    return image.shape[:2]
