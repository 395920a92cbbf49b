"""Replay memories of preallocated numpy arrays, sampled on the host (no JAX): the paper's buffer with
n-step returns (``buffer``), the frame-once buffer (``frames``), prioritized sampling over a sum tree
(``prioritized``, ``sumtree``), a demonstration's store (``demonstration``) and the batch they hand
the learner (``batch``)."""

from jax_mario.replay.batch import Batch
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.replay.frames import FrameReplayBuffer

__all__ = ["Batch", "FrameReplayBuffer", "ReplayBuffer"]
