"""Proportional prioritized experience replay (Schaul et al. 2016), around either replay buffer.

Schaul et al., "Prioritized Experience Replay" (ICLR 2016), the proportional variant:

- transition i is drawn with probability P(i) = p_i^alpha / sum_k p_k^alpha (equation 1),
  p_i = |delta_i| + eps its last |TD error| (section 3.3); a sum tree holds the p_i^alpha;
- a batch of B is drawn stratified: the total split into B equal segments, one uniform
  draw in each (Appendix B.2.1);
- each sample's loss is weighted by w_i = (N P(i))^-beta / max_j w_j (section 3.4,
  Algorithm 1 line 10), the max over the batch, with beta annealed linearly from beta_0
  to 1 over the run;
- a new transition gets the largest priority seen so far, so that it is replayed at
  least once soon (Algorithm 1 line 6); 1 before any.

:class:`PrioritizedReplay` wraps a :class:`jax_mario.replay.buffer.ReplayBuffer` or
:class:`jax_mario.replay.frames.FrameReplayBuffer` and has their interface, plus
:meth:`PrioritizedReplay.update_priorities`, which the uniform buffers have as a no-op:
the training loop calls it after every update call whichever buffer it holds. Every
random number comes from the wrapped buffer's own checkpointed generator.

The |TD errors| of an update call are JAX arrays still being computed when they arrive
(dispatch is asynchronous, and the overlapped loop acts meanwhile), so they are kept
pending and written at the start of the next :meth:`~PrioritizedReplay.sample`: the
priorities of update call n are in the tree just before the batches of call n + 1 are
drawn, in either loop, deterministically.
"""

from __future__ import annotations

import numpy as np

from jax_mario.replay.batch import Batch
from jax_mario.replay.sumtree import SumTree


def stratified_prefix_sums(total: float, batch_size: int, rng: np.random.Generator) -> np.ndarray:
    """One uniform draw in each of ``batch_size`` equal segments of [0, total) (Schaul et al., App. B.2.1)."""
    return (np.arange(batch_size) + rng.random(batch_size)) * (total / batch_size)


def importance_weights(probabilities: np.ndarray, n: int, beta: float) -> np.ndarray:
    """w_i = (n P(i))^-beta / max_j w_j over the batch (Schaul et al., section 3.4), as float32.

    Any constant factor in the probabilities cancels in the normalisation, so P(i) may be
    the probability before transitions that cannot be drawn are excluded.
    """
    w = (n * np.asarray(probabilities, np.float64)) ** -beta
    return (w / w.max()).astype(np.float32)


def annealed_beta(beta0: float, steps: int, beta_steps: int) -> float:
    """beta_0 linearly to 1 over ``beta_steps`` agent steps, then 1 (Schaul et al., section 3.4)."""
    return min(1.0, beta0 + (1.0 - beta0) * steps / beta_steps)


def overwritten(idx: np.ndarray, index_then: int, stored_then: int, stored_now: int, capacity: int) -> np.ndarray:
    """Which ring positions ``idx`` were written since the ring's write index was ``index_then``
    and its count of stored transitions ``stored_then`` (writes go to consecutive positions)."""
    written = stored_now - stored_then
    if written >= capacity:
        return np.ones(np.shape(idx), bool)
    return (idx - index_then) % capacity < written


class PrioritizedReplay:
    """A replay buffer that draws transitions in proportion to p_i^alpha and weights them (Schaul et al.)."""

    def __init__(self, buffer, alpha: float = 0.6, beta: float = 0.4, beta_steps: int = 1_000_000,
                 eps: float = 1e-6):
        if not alpha >= 0:
            raise ValueError(f"invalid priority alpha {alpha}: must be >= 0")
        if not 0 <= beta <= 1:
            raise ValueError(f"invalid priority beta {beta}: must be in [0, 1]")
        if beta_steps < 1:
            raise ValueError(f"invalid priority beta steps {beta_steps}: must be >= 1")
        if not eps > 0:
            raise ValueError(f"invalid priority eps {eps}: must be > 0")
        self.buffer = buffer
        self.alpha, self.beta0, self.beta_steps, self.eps = float(alpha), float(beta), int(beta_steps), float(eps)
        self.tree = SumTree(buffer.capacity)
        self.max_priority = 1.0  # the largest p_i seen so far: new transitions get it
        self.steps = 0  # agent steps recorded: beta's clock
        self.stored = 0  # transitions stored through this wrapper: tells which drawn positions were overwritten
        self._drawn: list[tuple] = []  # (idx, ring index, stored) of each batch since the last update_priorities
        self._pending: list[tuple] = []  # ([those batches], |TD| array) to write at the next sample
        if len(buffer):  # wrapped when already filled: what it holds is new to the priorities
            self.tree.set(np.arange(len(buffer)), 1.0)

    # -- the buffer's interface -------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.buffer)

    def __getattr__(self, name: str):
        if name == "buffer":  # not set yet (during unpickling): do not recurse
            raise AttributeError(name)
        return getattr(self.buffer, name)

    @property
    def capacity(self) -> int:
        return self.buffer.capacity

    @property
    def rng(self) -> np.random.Generator:
        return self.buffer.rng

    @property
    def nbytes(self) -> int:
        return self.buffer.nbytes + self.tree.nbytes

    def begin_episode(self, obs, stream: int = 0) -> None:
        self.buffer.begin_episode(obs, stream)

    def record(self, action: int, reward: float, next_obs, terminated: bool, truncated: bool,
               stream: int = 0) -> None:
        """One agent step of a stream; every transition it stores (an episode's end flushes up to
        n of them from the n-step window) gets the largest priority seen so far."""
        window = self.buffer.window(stream)
        held, start = len(window.items), self.buffer.index
        self.buffer.record(action, reward, next_obs, terminated, truncated, stream)
        # The window takes one step and gives back each transition it completes.
        self._stored_new(start, held + 1 - len(window.items))
        self.steps += 1

    def add(self, *transition, **named) -> None:
        """Store one finished transition (a :class:`jax_mario.replay.buffer.ReplayBuffer` only) at the max priority."""
        start = self.buffer.index
        self.buffer.add(*transition, **named)
        self._stored_new(start, 1)

    def _stored_new(self, start: int, count: int) -> None:
        if count > 0:
            self.tree.set((start + np.arange(count)) % self.capacity, self.max_priority ** self.alpha)
        self.stored += count

    # -- sampling -------------------------------------------------------------------------------

    @property
    def beta(self) -> float:
        """The importance-sampling exponent at the current agent step."""
        return annealed_beta(self.beta0, self.steps, self.beta_steps)

    def sample_indices(self, batch_size: int) -> np.ndarray:
        """``batch_size`` indices drawn stratified in proportion to the priorities; one that the
        buffer cannot give (a frame buffer's transition whose frames are gone) is drawn again from
        the whole distribution. The |TD errors| of the last update call are written first."""
        self._apply_pending()
        if batch_size > len(self):
            raise ValueError(f"cannot sample a batch of {batch_size} from a replay buffer holding "
                             f"{len(self)} transitions")
        total = self.tree.total()
        idx = self.tree.find(stratified_prefix_sums(total, batch_size, self.rng))
        dead = ~self.buffer.kept(idx)
        while dead.any():
            idx[dead] = self.tree.find(self.rng.random(int(dead.sum())) * total)
            dead = ~self.buffer.kept(idx)
        return idx

    def sample(self, batch_size: int) -> Batch:
        """A batch drawn by priority, with its importance weights in ``weight``."""
        idx = self.sample_indices(batch_size)
        weight = importance_weights(self.tree.get(idx) / self.tree.total(), len(self), self.beta)
        self._drawn.append((idx, self.buffer.index, self.stored))
        return self.buffer.gather(idx)._replace(weight=weight)

    # -- priorities -----------------------------------------------------------------------------

    def update_priorities(self, abs_td) -> None:
        """The |TD errors| of the update call just dispatched: shape (B,), or (K, B) for K batches,
        in the order the batches since the last call were drawn. Kept as given (not waited for)
        and written at the start of the next :meth:`sample`."""
        if not self._drawn:
            raise ValueError("update_priorities: no batch was drawn since the last call")
        wanted = sum(len(idx) for idx, _, _ in self._drawn)
        if int(np.size(abs_td)) != wanted:
            raise ValueError(f"update_priorities: {np.shape(abs_td)} |TD errors| for the {len(self._drawn)} "
                             f"batch(es) of {wanted} transitions drawn since the last call")
        self._pending.append((self._drawn, abs_td))
        self._drawn = []

    def _apply_pending(self) -> None:
        for batches, abs_td in self._pending:
            td = np.asarray(abs_td, np.float64).reshape(-1)  # waits for the update, if still running
            # A position rewritten since it was drawn holds a new transition: it keeps its max priority.
            keep = np.concatenate([~overwritten(idx, index, stored, self.stored, self.capacity)
                                   for idx, index, stored in batches])
            idx = np.concatenate([idx for idx, _, _ in batches])
            self._write(idx[keep], td[keep])
        self._pending = []

    def _write(self, idx: np.ndarray, abs_td: np.ndarray) -> None:
        """p_i = |delta_i| + eps, leaf p_i^alpha. A non-finite |TD| (a diverged update, which the
        training loop stops on) leaves the old priority: the tree never holds NaN."""
        if np.any(abs_td < 0):
            raise ValueError(f"update_priorities: |TD errors| must be >= 0, got {abs_td[abs_td < 0][:3].tolist()}")
        finite = np.isfinite(abs_td)
        if not finite.any():
            return
        p = abs_td[finite] + self.eps
        self.max_priority = max(self.max_priority, float(p.max()))
        self.tree.set(idx[finite], p ** self.alpha)

    # -- checkpoints ----------------------------------------------------------------------------

    def state(self) -> tuple[dict, dict]:
        """The buffer's (arrays, meta) with the priorities added: the tree's leaves, the max
        priority, the counters, and the batches drawn or |TD errors| received not yet written."""
        arrays, meta = self.buffer.state()
        pending = [(b, np.asarray(td, np.float64).reshape(-1)) for b, td in self._pending]
        batches = [batch for b, _ in pending for batch in b]
        arrays["priority_leaves"] = self.tree.leaves().copy()
        arrays["priority_pending_index"] = _concat([idx for idx, _, _ in batches], np.int64)
        arrays["priority_pending_td"] = _concat([td for _, td in pending], np.float64)
        arrays["priority_drawn_index"] = _concat([idx for idx, _, _ in self._drawn], np.int64)
        stamps = lambda bs: [[len(idx), int(index), int(stored)] for idx, index, stored in bs]  # noqa: E731
        meta["priority"] = {"alpha": self.alpha, "beta": self.beta0, "beta_steps": self.beta_steps, "eps": self.eps,
                            "max_priority": self.max_priority, "steps": self.steps, "stored": self.stored,
                            "pending": stamps(batches), "drawn": stamps(self._drawn)}
        return arrays, meta

    def load_state(self, arrays: dict, meta: dict) -> None:
        if "priority" not in meta:
            raise ValueError("holds a uniform replay buffer, the config asks for prioritized replay")
        prio = meta["priority"]
        self.buffer.load_state({k: v for k, v in arrays.items() if not k.startswith("priority_")},
                               {k: v for k, v in meta.items() if k != "priority"})
        self.tree.load(arrays["priority_leaves"])
        self.max_priority, self.steps, self.stored = float(prio["max_priority"]), prio["steps"], prio["stored"]
        pending = _split(arrays["priority_pending_index"], prio["pending"])
        td = np.asarray(arrays["priority_pending_td"], np.float64)
        if td.shape != (sum(len(idx) for idx, _, _ in pending),):
            raise ValueError(f"priority_pending_td holds {list(td.shape)} values for {len(pending)} batches")
        self._pending = [(pending, td)] if pending else []
        self._drawn = _split(arrays["priority_drawn_index"], prio["drawn"])


def _concat(parts: list, dtype) -> np.ndarray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)


def _split(flat: np.ndarray, stamps: list) -> list[tuple]:
    """Batches (idx, ring index, stored) from their concatenated indices and [length, index, stored] stamps."""
    flat = np.asarray(flat, np.int64)
    if flat.shape != (sum(n for n, _, _ in stamps),):
        raise ValueError(f"priority indices hold {list(flat.shape)} values for batches of {[s[0] for s in stamps]}")
    ends = np.cumsum([n for n, _, _ in stamps]).tolist()
    starts = [0, *ends[:-1]]
    return [(flat[a:b].copy(), index, stored) for (a, b), (_, index, stored) in zip(zip(starts, ends), stamps)]
