"""Experience replay as the paper built it (section 3.4).

Separate preallocated arrays for state, action, reward, next state and done, a ring
index that overwrites the oldest entry once full, and the same uniformly drawn
indices for every array. Observations are stored as uint8, not float32 as the
paper's code did: 30,000 transitions take 1.7 GB instead of 6.8 GB.
"""

from __future__ import annotations

import os
from collections import deque

import numpy as np

from jax_mario.learner import Batch


def available_memory() -> int | None:
    """Bytes of memory the system can give without swapping (Linux MemAvailable), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def transition_bytes(obs_shape: tuple[int, ...]) -> int:
    """Bytes one stored transition takes: two uint8 stacks, int32 action and horizon, float32 reward and done."""
    return 2 * int(np.prod(obs_shape)) + 4 * 4


class ReplayBuffer:
    """A ring buffer of transitions in preallocated numpy arrays, sampled on the host."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], seed: int):
        if capacity < 1:
            raise ValueError(f"invalid replay capacity {capacity}: must be >= 1")
        self.capacity, self.obs_shape = capacity, tuple(obs_shape)
        need, free = capacity * transition_bytes(self.obs_shape), available_memory()
        if free is not None and need > free:
            raise MemoryError(
                f"a replay buffer of {capacity:,} transitions needs {need / 1e9:.2f} GB "
                f"but only {free / 1e9:.2f} GB is available: lower --buffer-size"
            )
        self.obs = np.zeros((capacity, *self.obs_shape), np.uint8)
        self.next_obs = np.zeros((capacity, *self.obs_shape), np.uint8)
        self.action = np.zeros(capacity, np.int32)
        self.reward = np.zeros(capacity, np.float32)
        self.done = np.zeros(capacity, np.float32)
        self.horizon = np.zeros(capacity, np.int32)
        self.index = 0  # where the next transition goes
        self.size = 0  # how many are stored
        self.rng = np.random.default_rng(seed)

    @property
    def nbytes(self) -> int:
        """Bytes the arrays take once written (numpy reserves them lazily)."""
        return sum(a.nbytes for a in (self.obs, self.next_obs, self.action, self.reward, self.done, self.horizon))

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action: int, reward: float, next_obs, done: bool, horizon: int = 1) -> None:
        """Store one transition, overwriting the oldest when full.

        ``done`` should be True only when the episode terminated (death or flag): a
        truncated episode's next state still has a value to bootstrap from. ``horizon``
        is how many rewards ``reward`` sums (see :class:`NStepWindow`).
        """
        i = self.index
        self.obs[i] = obs
        self.action[i] = action
        self.reward[i] = reward
        self.next_obs[i] = next_obs
        self.done[i] = done
        self.horizon[i] = horizon
        self.index = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample_indices(self, batch_size: int) -> np.ndarray:
        """``batch_size`` indices drawn uniformly, with replacement, from the filled part."""
        if batch_size > self.size:
            raise ValueError(
                f"cannot sample a batch of {batch_size} from a replay buffer holding {self.size} transitions"
            )
        return self.rng.integers(0, self.size, size=batch_size)

    def sample(self, batch_size: int) -> Batch:
        """A batch of transitions, the same indices for every array."""
        idx = self.sample_indices(batch_size)
        return Batch(self.obs[idx], self.action[idx], self.reward[idx], self.next_obs[idx], self.done[idx],
                     self.horizon[idx])


class NStepWindow:
    """Turns one-step transitions into n-step ones before they are stored (Sutton and Barto, ch. 7).

    The transition from s_t is stored once s_{t+n} is known, with reward
    r_t + g r_{t+1} + ... + g^(n-1) r_{t+n-1} and horizon n; the learner discounts its
    bootstrap by g^n. At the end of an episode the last, shorter windows are flushed
    with their own horizons. With n = 1 transitions pass through unchanged.
    """

    def __init__(self, n: int, gamma: float):
        if n < 1:
            raise ValueError(f"invalid n-step {n}: must be >= 1")
        self.n, self.gamma = n, gamma
        self.items: deque = deque()

    def push(self, obs, action: int, reward: float, next_obs, terminated: bool, truncated: bool) -> list[tuple]:
        """Add one step; return the transitions (obs, action, reward, next_obs, done, horizon) now complete."""
        self.items.append((obs, action, reward))
        out = []
        if len(self.items) == self.n:
            out.append(self._emit(next_obs, terminated))
        if terminated or truncated:
            while self.items:
                out.append(self._emit(next_obs, terminated))
        return out

    def _emit(self, next_obs, done: bool) -> tuple:
        horizon = len(self.items)
        ret = sum(self.gamma**k * r for k, (_, _, r) in enumerate(self.items))
        obs, action, _ = self.items.popleft()
        return obs, action, ret, next_obs, done, horizon
