"""A small pixel environment that tells a learning DQN from a broken one, in CI time.

The corridor has ``length`` cells drawn across an 84x84 frame; the agent (a white
block) starts in cell 1. ``right`` moves one cell right, ``left`` one cell left.
Reaching the last cell pays +1 and ends the episode; stepping into cell 0 pays a
bait of +0.1 and ends it too; after ``max_steps`` steps the episode is truncated.

The optimal return is exactly 1 (``length - 2`` right moves). The bait is one move
away, so a myopic policy takes it and scores 0.1; a uniformly random walk from cell 1
reaches the far end before cell 0 with probability 1 / (length - 1), scoring about 0.28
for the default length 6. Solving it means valuing a reward four moves ahead through
bootstrapped targets, seen through the same (4, 84, 84) uint8 observations, CNN,
replay and training loop as Mario.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

OPTIMAL_RETURN = 1.0
BAIT = 0.1
ACTIONS = ("left", "right")


class Corridor(gym.Env):
    """The corridor with frame-stacked pixel observations, newest frame last."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, length: int = 6, max_steps: int = 20, frame_stack: int = 4, render_mode=None):
        if length < 3:
            raise ValueError(f"invalid corridor length {length}: must be >= 3")
        self.length, self.max_steps, self.render_mode = length, max_steps, render_mode
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self.observation_space = gym.spaces.Box(0, 255, (frame_stack, 84, 84), np.uint8)
        self._stack = np.zeros(self.observation_space.shape, np.uint8)
        self.frames: list[np.ndarray] = []

    def _frame(self) -> np.ndarray:
        """A dim corridor, a bright goal cell and the agent as a white block in its cell."""
        frame = np.full((84, 84), 40, np.uint8)
        edges = np.linspace(0, 84, self.length + 1).astype(int)
        frame[30:54, edges[-2]:edges[-1]] = 120
        frame[30:54, edges[self.pos]:edges[self.pos + 1]] = 255
        return frame

    def _observe(self, reset: bool):
        frame = self._frame()
        if reset:
            self._stack[:] = frame
        else:
            self._stack[:-1] = self._stack[1:]
            self._stack[-1] = frame
        if self.render_mode == "rgb_array":
            self.frames = [np.repeat(frame[..., None], 3, axis=-1)]
        return self._stack.copy()

    def _info(self, reward: float) -> dict:
        return {"x_pos": self.pos, "flag_get": self.pos == self.length - 1, "reward": reward}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = 1, 0
        return self._observe(reset=True), self._info(0.0)

    def step(self, action):
        self.pos += 1 if int(action) == 1 else -1
        self.t += 1
        reward = OPTIMAL_RETURN if self.pos == self.length - 1 else BAIT if self.pos == 0 else 0.0
        terminated = self.pos in (0, self.length - 1)
        truncated = not terminated and self.t >= self.max_steps
        return self._observe(reset=False), reward, terminated, truncated, self._info(reward)

    def solution(self) -> list[int]:
        """The shortest way to the goal, ``length - 2`` moves right: the corridor's demonstration."""
        return [ACTIONS.index("right")] * (self.length - 2)

    def snapshot(self) -> tuple:
        """The state between steps (position, step count, frame stack), for frontier restarts."""
        return self.pos, self.t, self._stack.copy()

    def restore(self, snapshot: tuple):
        """Continue from a :meth:`snapshot`; returns ``(obs, info)`` as :meth:`reset`."""
        self.pos, self.t, stack = snapshot
        self._stack[:] = stack
        if self.render_mode == "rgb_array":
            self.frames = [np.repeat(self._frame()[..., None], 3, axis=-1)]
        return self._stack.copy(), self._info(0.0)

    def render(self):
        return self.frames[-1] if self.render_mode == "rgb_array" else None

    def get_action_meanings(self) -> list[str]:
        return list(ACTIONS)
