"""A memory-lean replay buffer: each frame stored once, stacks rebuilt when sampling (as Dopamine).

A state is the stack of its episode's last ``S`` frames, the first frame repeated
before the episode's start (exactly how the environments build their stacks at reset).
The buffer keeps one ring of frames, each with a link to the frame before it in its
episode (itself for an episode's first frame), and per transition the absolute index of
its state's newest frame and of its next state's newest frame; a sampled stack follows
the links back ``S - 1`` times and so never crosses an episode boundary, even when
several environments' frames interleave in the ring.

Its transitions ring has the same capacity, index and sampling as
:class:`jax_mario.replay.buffer.ReplayBuffer`, so both return the same batches for the same
seed and steps. The frame ring is a little larger than the transition ring, because
an episode of T steps has T + 1 frames; should episodes be so short that a frame a
stored transition needs is overwritten, that transition is skipped when drawn.
About 7.5 KB a transition for Mario's 4x84x84 stacks against 56 KB: 1,000,000
transitions take 7.5 GB.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from jax_mario.replay.batch import Batch
from jax_mario.replay.buffer import Ring, check_memory, copy_in, ring_rows

INDEX_ARRAYS = ("obs_frame", "next_frame")


def frame_capacity(capacity: int) -> int:
    """Frames kept for ``capacity`` transitions: 1/16 more, for the extra frame of each episode."""
    return capacity + capacity // 16 + 64


def frame_transition_bytes(obs_shape: tuple[int, ...]) -> float:
    """Bytes a transition takes on average: its share of frames and their links, 2 indices, 4 scalars."""
    frame = int(np.prod(obs_shape[1:]))
    return (frame + 8) * (1 + 1 / 16) + 2 * 8 + 4 * 4


class FrameReplayBuffer(Ring):
    """Replay that stores every frame once; same interface and batches as ReplayBuffer."""

    RING_ARRAYS = INDEX_ARRAYS

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], seed: int, n_step: int = 1,
                 gamma: float = 0.9):
        self.stack, frame_shape = obs_shape[0], tuple(obs_shape[1:])
        self.frames_capacity = frame_capacity(capacity)
        check_memory(int(self.frames_capacity * (int(np.prod(frame_shape)) + 8) + capacity * 32),
                     f"a frame replay buffer of {capacity:,} transitions")
        super().__init__(capacity, obs_shape, seed, n_step, gamma)
        self.frames = np.zeros((self.frames_capacity, *frame_shape), np.uint8)
        # prev[k % F]: the frame before frame k in its episode (k itself for an episode's first frame).
        # Frames of several streams interleave in the ring; the links keep each episode's order.
        self.prev = np.zeros(self.frames_capacity, np.int64)
        for name in INDEX_ARRAYS:
            setattr(self, name, np.zeros(capacity, np.int64))
        self.written = 0  # frames written so far; frame k lives at k % frames_capacity

    @property
    def nbytes(self) -> int:
        arrays = (self.frames, self.prev, *(getattr(self, n) for n in (*INDEX_ARRAYS, *(s for s, _ in self.SCALARS))))
        return sum(a.nbytes for a in arrays)

    def _write(self, frame, prev: int | None) -> int:
        k = self.written
        self.frames[k % self.frames_capacity] = frame
        self.prev[k % self.frames_capacity] = k if prev is None else prev
        self.written += 1
        return k

    def write_mark(self) -> tuple:
        return (*super().write_mark(), self.written)

    def rows_written_since(self, mark: tuple) -> dict[str, list[tuple[int, int]]] | None:
        """As :meth:`Ring.rows_written_since`, the frame ring's ``frames`` and ``prev`` too."""
        rows = super().rows_written_since(mark)
        if rows is not None:
            frame_rows = ring_rows(mark[3] % self.frames_capacity, self.written - mark[3], self.frames_capacity)
            rows.update(frames=frame_rows, prev=frame_rows)
        return rows

    def begin_episode(self, obs, stream: int = 0) -> None:
        """An episode's first stack: after a reset, copies of one frame, stored once; after a
        restart from a save state (frontier restarts), its frames stored as a chain of links, so
        that following them back rebuilds this stack exactly."""
        obs = np.asarray(obs)
        if (obs == obs[-1]).all():
            self.current[stream] = self._write(obs[-1], None)
            return
        k = self._write(obs[0], None)
        for frame in obs[1:]:
            k = self._write(frame, k)
        self.current[stream] = k

    def record(self, action: int, reward: float, next_obs, terminated: bool, truncated: bool,
               stream: int = 0) -> None:
        """One agent step of a stream: store its new frame and the transitions it completes."""
        newest = self._write(np.asarray(next_obs)[-1], self.current[stream])
        window = self.window(stream)
        for obs_k, a, r, next_k, done, horizon in window.push(self.current[stream], action, reward, newest,
                                                              terminated, truncated):
            i = self._advance()
            self.obs_frame[i], self.next_frame[i] = obs_k, next_k
            self._put_scalars(i, a, r, done, horizon)
        self.current[stream] = newest

    def _chain(self, newest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frame indices (B, S) of the stacks ending at ``newest``, oldest first, and whether all are kept."""
        limit = self.written - self.frames_capacity
        ks, alive = [newest], newest >= limit
        for _ in range(self.stack - 1):
            k = np.where(alive, self.prev[ks[-1] % self.frames_capacity], ks[-1])
            alive &= k >= limit
            ks.append(k)
        return np.stack(ks[::-1], axis=1), alive

    def kept(self, idx: np.ndarray) -> np.ndarray:
        """Whether the frames of the states of transitions ``idx`` are all still in the frame ring;
        :meth:`sample` draws a transition whose frames are gone again."""
        return self._chain(self.obs_frame[idx])[1]

    def gather(self, idx: np.ndarray) -> Batch:
        """The transitions at ``idx`` (all :meth:`kept`) as a batch of rebuilt stacks."""
        obs_k, _ = self._chain(self.obs_frame[idx])
        next_k, _ = self._chain(self.next_frame[idx])  # newer frames of the same episodes: kept too
        frames = lambda k: self.frames[k % self.frames_capacity]
        return Batch(frames(obs_k), self.action[idx], self.reward[idx], frames(next_k), self.done[idx],
                     self.horizon[idx])

    def state(self) -> tuple[dict, dict]:
        n, kept = self.size, min(self.written, self.frames_capacity)
        arrays = {name: getattr(self, name)[:n] for name in (*INDEX_ARRAYS, *(s for s, _ in self.SCALARS))}
        arrays["frames"], arrays["prev"] = self.frames[:kept], self.prev[:kept]
        streams = [[stream, k, [[int(o), int(a), float(r)] for o, a, r in self.window(stream).items]]
                   for stream, k in self.current.items()]
        return arrays, {**self._ring_meta(), "written": self.written, "streams": streams}

    def load_state(self, arrays: dict, meta: dict) -> None:
        self._load_ring(arrays, meta)
        for name in INDEX_ARRAYS:
            copy_in(self, name, arrays, meta["size"])
        kept = min(meta["written"], self.frames_capacity)
        copy_in(self, "frames", arrays, kept)
        copy_in(self, "prev", arrays, kept)
        self.written, self.current, self.windows = meta["written"], {}, {}
        for stream, k, items in meta["streams"]:
            self.current[stream] = k
            self.window(stream).items = deque((o, a, r) for o, a, r in items)
