"""The paper's per-frame pieces (sections 2.2-2.3): its reward, the max-pool and the 84x84 resize.

Pure functions of numbers and arrays; jax_mario.envs.mario composes them into the environment.
"""

from __future__ import annotations

import cv2
import numpy as np

FRAME_SIZE = 84

# Section 2.3: death penalty and the clip of the per-frame reward.
DEATH_PENALTY = -25
REWARD_CLIP = 15
# A jump of x_pos by more than this in one frame is a reset or warp, not progress.
MAX_FRAME_DX = 5


def paper_frame_reward(
    x_pos: int, x_last: int, time: int, time_last: int, dying: bool
) -> tuple[float, float]:
    """The paper's reward for one emulator frame (section 2.3), unclipped and clipped.

    r = clip(V + C + D, -15, 15) with V = x_pos - x_last (0 when |V| > 5: a reset
    or warp, not a move), C = time - time_last (0 when the clock goes up, so -1 on
    a tick) and D = -25 on a frame where Mario is dying or dead.
    """
    v = x_pos - x_last
    if abs(v) > MAX_FRAME_DX:
        v = 0
    c = min(time - time_last, 0)
    d = DEATH_PENALTY if dying else 0
    r = float(v + c + d)
    return r, float(min(max(r, -REWARD_CLIP), REWARD_CLIP))


def max_pool(older: np.ndarray, newer: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Pixel-wise max of two consecutive frames (Mnih et al. 2015), removing NES sprite flicker."""
    return np.maximum(older, newer, out=out)


def downsample(gray: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """A 240x256 grayscale screen resized to 84x84 uint8 (section 2.2), area-averaged as the Atari DQN."""
    return cv2.resize(gray, (FRAME_SIZE, FRAME_SIZE), dst=out, interpolation=cv2.INTER_AREA)
