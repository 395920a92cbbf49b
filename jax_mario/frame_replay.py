"""A memory-lean replay buffer: each frame stored once, stacks rebuilt when sampling (as Dopamine).

A state is the stack of its episode's last ``S`` frames, the first frame repeated
before the episode's start (exactly how the environments build their stacks at reset).
The buffer keeps one ring of frames and, per transition, the absolute index of its
state's newest frame, of its next state's newest frame and of its episode's first
frame; a sampled stack gathers frames ``max(start, t - S + 1) .. t`` and so never
crosses an episode boundary.

Its transitions ring has the same capacity, index and sampling as
:class:`jax_mario.replay.ReplayBuffer`, so both return the same batches for the same
seed and steps. The frame ring is a little larger than the transition ring, because
an episode of T steps has T + 1 frames; should episodes be so short that a frame a
stored transition needs is overwritten, that transition is skipped when drawn.
About 7.5 KB a transition for Mario's 4x84x84 stacks against 56 KB: 1,000,000
transitions take 7.5 GB.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from jax_mario.learner import Batch
from jax_mario.replay import Ring, _copy_in, check_memory

INDEX_ARRAYS = ("obs_frame", "next_frame", "start_frame")


def frame_capacity(capacity: int) -> int:
    """Frames kept for ``capacity`` transitions: 1/16 more, for the extra frame of each episode."""
    return capacity + capacity // 16 + 64


def frame_transition_bytes(obs_shape: tuple[int, ...]) -> float:
    """Bytes a transition takes on average: its share of frames plus 3 int64 indices and 4 scalars."""
    frame = int(np.prod(obs_shape[1:]))
    return frame * (1 + 1 / 16) + 3 * 8 + 4 * 4


class FrameReplayBuffer(Ring):
    """Replay that stores every frame once; same interface and batches as ReplayBuffer."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], seed: int, n_step: int = 1,
                 gamma: float = 0.9):
        self.stack, frame_shape = obs_shape[0], tuple(obs_shape[1:])
        self.frames_capacity = frame_capacity(capacity)
        check_memory(self.frames_capacity * int(np.prod(frame_shape)) + capacity * 40,
                     f"a frame replay buffer of {capacity:,} transitions")
        super().__init__(capacity, obs_shape, seed, n_step, gamma)
        self.frames = np.zeros((self.frames_capacity, *frame_shape), np.uint8)
        for name in INDEX_ARRAYS:
            setattr(self, name, np.zeros(capacity, np.int64))
        self.written = 0  # frames written so far; frame k lives at k % frames_capacity
        self._start = self._current = -1  # the episode's first frame and the current state's newest

    @property
    def nbytes(self) -> int:
        return self.frames.nbytes + sum(getattr(self, n).nbytes for n in (*INDEX_ARRAYS, *(s for s, _ in self.SCALARS)))

    def _write(self, frame) -> int:
        k = self.written
        self.frames[k % self.frames_capacity] = frame
        self.written += 1
        return k

    def begin_episode(self, obs) -> None:
        """The reset observation: a stack of copies of the episode's first frame."""
        obs = np.asarray(obs)
        if not (obs == obs[-1]).all():
            raise ValueError("FrameReplayBuffer.begin_episode needs a reset stack (copies of one frame)")
        self._start = self._current = self._write(obs[-1])

    def record(self, action: int, reward: float, next_obs, terminated: bool, truncated: bool) -> None:
        """One agent step: store its new frame and the transitions it completes."""
        newest = self._write(np.asarray(next_obs)[-1])
        for obs_k, a, r, next_k, done, horizon in self.window.push(self._current, action, reward, newest,
                                                                   terminated, truncated):
            i = self._advance()
            self.obs_frame[i], self.next_frame[i], self.start_frame[i] = obs_k, next_k, self._start
            self._put_scalars(i, a, r, done, horizon)
        self._current = newest

    def _stacks(self, newest: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(B, S, H, W) stacks ending at frames ``newest``, the first frame repeated before ``start``."""
        k = np.maximum(start[:, None], newest[:, None] + np.arange(1 - self.stack, 1))
        return self.frames[k % self.frames_capacity]

    def _alive(self, idx: np.ndarray) -> np.ndarray:
        oldest_needed = np.maximum(self.start_frame[idx], self.obs_frame[idx] - (self.stack - 1))
        return oldest_needed >= self.written - self.frames_capacity

    def sample(self, batch_size: int) -> Batch:
        """A batch drawn as ReplayBuffer draws it; a transition whose frames are gone is drawn again."""
        idx = self.sample_indices(batch_size)
        dead = ~self._alive(idx)
        while dead.any():
            idx[dead] = self.rng.integers(0, self.size, size=int(dead.sum()))
            dead = ~self._alive(idx)
        start = self.start_frame[idx]
        return Batch(self._stacks(self.obs_frame[idx], start), self.action[idx], self.reward[idx],
                     self._stacks(self.next_frame[idx], start), self.done[idx], self.horizon[idx])

    def state(self) -> tuple[dict, dict]:
        n = self.size
        arrays = {name: getattr(self, name)[:n] for name in (*INDEX_ARRAYS, *(s for s, _ in self.SCALARS))}
        arrays["frames"] = self.frames[: min(self.written, self.frames_capacity)]
        items = list(self.window.items)
        meta = {**self._ring_meta(), "written": self.written, "start": self._start, "current": self._current,
                "window": [[int(k), int(a), float(r)] for k, a, r in items]}
        return arrays, meta

    def load_state(self, arrays: dict, meta: dict) -> None:
        self._load_ring(arrays, meta)
        for name in INDEX_ARRAYS:
            _copy_in(self, name, arrays, meta["size"])
        _copy_in(self, "frames", arrays, min(meta["written"], self.frames_capacity))
        self.written, self._start, self._current = meta["written"], meta["start"], meta["current"]
        self.window.items = deque((k, a, r) for k, a, r in meta["window"])
