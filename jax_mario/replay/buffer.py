"""Experience replay as the paper built it (section 3.4), and n-step transitions.

Separate preallocated arrays for state, action, reward, next state and done, a ring
index that overwrites the oldest entry once full, and the same uniformly drawn
indices for every array. Observations are stored as uint8, not float32 as the
paper's code did: 30,000 transitions take 1.7 GB instead of 6.8 GB. For large buffers
:class:`jax_mario.replay.frames.FrameReplayBuffer` stores each frame once instead.

Both buffers are fed an episode at a time: :meth:`begin_episode` with the reset
observation, then :meth:`record` after every agent step; an :class:`NStepWindow` inside
turns the steps into (n-step) transitions. Several environments feed one buffer as
separate ``stream``s. ``add`` stores a finished transition directly.
"""

from __future__ import annotations

import os
from collections import deque

import numpy as np

from jax_mario.replay.batch import Batch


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


def ring_rows(start: int, count: int, capacity: int) -> list[tuple[int, int]]:
    """The [start, stop) row ranges that ``count`` consecutive writes from ``start`` touch in a ring."""
    if count >= capacity:
        return [(0, capacity)]
    end = start + count
    return [(start, min(end, capacity))] + ([(0, end - capacity)] if end > capacity else [])


def check_memory(need: int, what: str) -> None:
    """Fail before allocating, rather than swap, when the machine cannot hold ``need`` bytes."""
    free = available_memory()
    if free is not None and need > free:
        raise MemoryError(f"{what} needs {need / 1e9:.2f} GB but only {free / 1e9:.2f} GB is available: "
                          "lower --buffer-size")


class NStepWindow:
    """Turns one-step transitions into n-step ones before they are stored (Sutton and Barto, ch. 7).

    The transition from s_t is stored once s_{t+n} is known, with reward
    r_t + g r_{t+1} + ... + g^(n-1) r_{t+n-1} and horizon n; the learner discounts its
    bootstrap by g^n. At the end of an episode the last, shorter windows are flushed
    with their own horizons. With n = 1 transitions pass through unchanged. States are
    whatever the caller pushes: observation arrays, or frame indices.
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


class Ring:
    """What both buffers share: a ring of transitions, uniform sampling, the n-step window."""

    #: names of the per-transition arrays, in the order of ``add``'s arguments after the states
    SCALARS = (("action", np.int32), ("reward", np.float32), ("done", np.float32), ("horizon", np.int32))
    #: the other arrays indexed by ring position (a subclass's states)
    RING_ARRAYS: tuple[str, ...] = ()

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], seed: int, n_step: int, gamma: float):
        if capacity < 1:
            raise ValueError(f"invalid replay capacity {capacity}: must be >= 1")
        self.capacity, self.obs_shape = capacity, tuple(obs_shape)
        for name, dtype in self.SCALARS:
            setattr(self, name, np.zeros(capacity, dtype))
        self.index = 0  # where the next transition goes
        self.size = 0  # how many are stored
        self.added, self.epoch = 0, object()  # stores so far, and a token new with every load: see write_mark
        self.rng = np.random.default_rng(seed)
        if n_step < 1:
            raise ValueError(f"invalid n-step {n_step}: must be >= 1")
        self.n_step, self.gamma = n_step, gamma
        # Per stream (one per environment): the current state and the n-step window.
        self.current: dict[int, object] = {}
        self.windows: dict[int, NStepWindow] = {}

    def __len__(self) -> int:
        return self.size

    def window(self, stream: int) -> NStepWindow:
        """A stream's n-step window, made on first use (prioritized replay reads it to count what a step stores)."""
        if stream not in self.windows:
            self.windows[stream] = NStepWindow(self.n_step, self.gamma)
        return self.windows[stream]

    def _advance(self) -> int:
        i = self.index
        self.index = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.added += 1
        return i

    def write_mark(self) -> tuple:
        """Where the writes stand now, for :meth:`rows_written_since` (checkpoints that rewrite
        only what changed keep the mark of the state they saved)."""
        return (self.epoch, self.added, self.index)

    def rows_written_since(self, mark: tuple) -> dict[str, list[tuple[int, int]]] | None:
        """Per array of :meth:`state` indexed by ring position, the [start, stop) rows that can
        have changed since ``mark``; arrays not named may all have. None when anything may have
        (the buffer was loaded since, or the mark is another buffer's). Counts only writes
        through ``add``/``record``: code writing the arrays directly must not rely on it."""
        epoch, added, index = mark[:3]
        if epoch is not self.epoch:
            return None
        rows = ring_rows(index, self.added - added, self.capacity)
        return {name: rows for name in (*self.RING_ARRAYS, *(s for s, _ in self.SCALARS))}

    def _put_scalars(self, i: int, action, reward, done, horizon) -> None:
        self.action[i], self.reward[i], self.done[i], self.horizon[i] = action, reward, done, horizon

    def sample_indices(self, batch_size: int) -> np.ndarray:
        """``batch_size`` indices drawn uniformly, with replacement, from the filled part."""
        if batch_size > self.size:
            raise ValueError(
                f"cannot sample a batch of {batch_size} from a replay buffer holding {self.size} transitions"
            )
        return self.rng.integers(0, self.size, size=batch_size)

    def kept(self, idx: np.ndarray) -> np.ndarray:
        """Which of the transitions ``idx`` can still be drawn (all of them, unless a buffer loses data)."""
        return np.ones(np.shape(idx), bool)

    def sample(self, batch_size: int) -> Batch:
        """A batch drawn uniformly, the same indices for every array; a transition that is not
        :meth:`kept` is drawn again."""
        idx = self.sample_indices(batch_size)
        dead = ~self.kept(idx)
        while dead.any():
            idx[dead] = self.rng.integers(0, self.size, size=int(dead.sum()))
            dead = ~self.kept(idx)
        return self.gather(idx)

    def update_priorities(self, abs_td) -> None:
        """Uniform replay keeps no priorities: the |TD errors| of an update are ignored.

        :class:`jax_mario.replay.prioritized.PrioritizedReplay` uses them; having this here lets the
        training loop pass them on whichever buffer it holds.
        """

    def _ring_meta(self) -> dict:
        return {"kind": type(self).__name__, "capacity": self.capacity, "size": self.size, "index": self.index,
                "rng": self.rng.bit_generator.state}

    def _load_ring(self, arrays: dict, meta: dict) -> None:
        if meta.get("kind") != type(self).__name__ or meta["capacity"] != self.capacity:
            raise ValueError(f"holds a {meta.get('kind')} of {meta.get('capacity')} transitions, the config "
                             f"asks for a {type(self).__name__} of {self.capacity}")
        if "priority" in meta:
            raise ValueError("holds a prioritized replay buffer, the config asks for uniform replay")
        n = meta["size"]
        for name, dtype in self.SCALARS:
            copy_in(self, name, arrays, n)
        self.size, self.index = n, meta["index"]
        self.rng.bit_generator.state = meta["rng"]
        self.epoch = object()  # every row may differ from what a mark saw


def copy_in(buffer, name: str, arrays: dict, n: int) -> None:
    """Restore ``buffer.<name>[:n]`` from ``arrays[name]``, checking its shape and dtype."""
    target, array = getattr(buffer, name), arrays[name]
    if array.shape != (n, *target.shape[1:]) or array.dtype != target.dtype:
        raise ValueError(f"{name} holds {array.dtype}{list(array.shape)}, expected "
                         f"{target.dtype}{[n, *target.shape[1:]]}")
    target[:n] = array


class ReplayBuffer(Ring):
    """The paper's buffer: state and next state stored whole, as uint8 stacks."""

    RING_ARRAYS = ("obs", "next_obs")

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], seed: int, n_step: int = 1,
                 gamma: float = 0.9):
        check_memory(capacity * transition_bytes(obs_shape), f"a replay buffer of {capacity:,} transitions")
        super().__init__(capacity, obs_shape, seed, n_step, gamma)
        self.obs = np.zeros((capacity, *self.obs_shape), np.uint8)
        self.next_obs = np.zeros((capacity, *self.obs_shape), np.uint8)

    @property
    def nbytes(self) -> int:
        """Bytes the arrays take once written (numpy reserves them lazily)."""
        return self.obs.nbytes + self.next_obs.nbytes + sum(getattr(self, n).nbytes for n, _ in self.SCALARS)

    def add(self, obs, action: int, reward: float, next_obs, done: bool, horizon: int = 1) -> None:
        """Store one transition, overwriting the oldest when full.

        ``done`` should be True only when the episode terminated (death or flag): a
        truncated episode's next state still has a value to bootstrap from. ``horizon``
        is how many rewards ``reward`` sums (see :class:`NStepWindow`).
        """
        i = self._advance()
        self.obs[i], self.next_obs[i] = obs, next_obs
        self._put_scalars(i, action, reward, done, horizon)

    def begin_episode(self, obs, stream: int = 0) -> None:
        self.current[stream] = obs

    def record(self, action: int, reward: float, next_obs, terminated: bool, truncated: bool,
               stream: int = 0) -> None:
        """One agent step from the stream's current state; stores the transitions it completes."""
        window = self.window(stream)
        for transition in window.push(self.current[stream], action, reward, next_obs, terminated, truncated):
            self.add(*transition)
        self.current[stream] = next_obs

    def gather(self, idx: np.ndarray) -> Batch:
        """The transitions at ``idx`` as a batch."""
        return Batch(self.obs[idx], self.action[idx], self.reward[idx], self.next_obs[idx], self.done[idx],
                     self.horizon[idx])

    def state(self) -> tuple[dict, dict]:
        """(arrays, JSON-able meta) from which :meth:`load_state` rebuilds this buffer exactly."""
        n = self.size
        arrays = {name: getattr(self, name)[:n] for name in ("obs", "next_obs", *(s for s, _ in self.SCALARS))}
        streams = []
        for stream, obs in self.current.items():
            items = list(self.window(stream).items)
            arrays[f"window_obs_{stream}"] = np.array([o for o, _, _ in items], np.uint8).reshape(-1, *self.obs_shape)
            arrays[f"current_{stream}"] = np.asarray(obs, np.uint8).reshape(self.obs_shape)
            streams.append([stream, [[int(a), float(r)] for _, a, r in items]])
        return arrays, {**self._ring_meta(), "streams": streams}

    def load_state(self, arrays: dict, meta: dict) -> None:
        self._load_ring(arrays, meta)
        for name in ("obs", "next_obs"):
            copy_in(self, name, arrays, meta["size"])
        self.current, self.windows = {}, {}
        for stream, items in meta["streams"]:
            self.current[stream] = arrays[f"current_{stream}"]
            self.window(stream).items = deque(
                (o, a, r) for o, (a, r) in zip(arrays[f"window_obs_{stream}"], items))
