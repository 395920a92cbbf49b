"""Replay with a demonstration in it for good (DQfD, Hester et al. 2018, section 3).

DQfD keeps the demonstration's transitions in the replay buffer permanently, beside the
agent's, which the ring overwrites as usual. Here they live in a store of their own that is
filled once and never written again, and every batch of B takes k = round(share B) of its
transitions from the store (uniformly) after B - k of the agent's (uniformly or by priority).
DQfD instead draws both from one prioritized buffer with a bonus on the demonstration's
priorities, so their share of the batch floats with the TD errors; a fixed share keeps the
demonstration in every batch whatever the priorities do, and is one number to report.

The batch marks the store's samples in ``Batch.demo`` (1, or ``margin_scale`` while the demonstration
is annealed, jax_mario.training.demo_anneal): the learner's large-margin loss applies to them alone.
Their importance weight is 1, the largest prioritized replay gives.
Host-side: no JAX.
"""

from __future__ import annotations

import numpy as np

from jax_mario.replay.batch import Batch
from jax_mario.replay.buffer import ReplayBuffer


def demo_count(batch_size: int, share: float) -> int:
    """How many of a batch's ``batch_size`` transitions come from the demonstration: round(share B)."""
    return int(round(share * batch_size))


def fill_store(env, actions: list[int], seed: int, n_step: int, gamma: float, repairs=()) -> ReplayBuffer:
    """Play the demonstration ``actions`` once from the level start through ``env`` (the run's own
    pipeline) into a buffer that holds exactly its transitions, n-step like every other, and of
    each repair that reached the flag (jax_mario.demo.repairs) the transitions after its wrong action.
    ValueError if an episode ends early or does not end at the flag."""
    paths = [(list(actions), 0)] + [(r.actions, r.shown_from) for r in repairs if r.flag]
    store = ReplayBuffer(sum(len(a) - k for a, k in paths), env.observation_space.shape, seed, n_step, gamma)
    for path, shown_from in paths:
        _play_into(store, env, path, shown_from)
    return store


def _play_into(store: ReplayBuffer, env, actions: list[int], shown_from: int) -> None:
    """Play ``actions`` from the level start; record the transitions from step ``shown_from`` on."""
    obs, _ = env.reset()
    flag = False
    for t, a in enumerate(actions):
        if t == shown_from:
            store.begin_episode(obs)
        obs, reward, terminated, truncated, info = env.step(int(a))
        if (terminated or truncated) and t != len(actions) - 1:
            raise ValueError(f"the demonstration's episode ended at its step {t + 1} of {len(actions)}")
        if t >= shown_from:
            store.record(int(a), float(reward), obs, terminated, truncated or t == len(actions) - 1)
        flag = bool(info["flag_get"])
    if not flag:
        raise ValueError(f"the demonstration's {len(actions)} actions do not reach the flag through this pipeline")


class DemoReplay:
    """The agent's replay buffer (any of them) and a demonstration's store; see the module doc."""

    def __init__(self, agent, store: ReplayBuffer, share: float):
        if not 0 <= share < 1:
            raise ValueError(f"invalid demonstration share {share}: must be in [0, 1)")
        self.agent, self.store, self.share = agent, store, float(share)
        self.margin_scale = 1.0  # the large-margin loss's weight on each demonstration sample, as marked in demo
        self._split: list[int] = []  # each drawn batch's agent part, until update_priorities

    def __len__(self) -> int:
        return len(self.agent)

    def __getattr__(self, name: str):
        if name in ("agent", "store"):  # not set yet: do not recurse
            raise AttributeError(name)
        return getattr(self.agent, name)

    def begin_episode(self, obs, stream: int = 0) -> None:
        self.agent.begin_episode(obs, stream)

    def record(self, action: int, reward: float, next_obs, terminated: bool, truncated: bool,
               stream: int = 0) -> None:
        self.agent.record(action, reward, next_obs, terminated, truncated, stream)

    def add(self, *transition, **named) -> None:
        self.agent.add(*transition, **named)

    @property
    def nbytes(self) -> int:
        return self.agent.nbytes + self.store.nbytes

    def sample(self, batch_size: int) -> Batch:
        """B - k of the agent's transitions, then k of the demonstration's, marked in ``demo``."""
        k = demo_count(batch_size, self.share)
        own = self.agent.sample(batch_size - k)
        shown = self._draw(k)
        self._split.append(batch_size - k)
        weight = None if own.weight is None else np.concatenate([own.weight, np.ones(k, own.weight.dtype)])
        demo = np.concatenate([np.zeros(batch_size - k, np.float32), np.full(k, self.margin_scale, np.float32)])
        fields = [np.concatenate([a, b]) for a, b in zip(own[:6], shown[:6])]
        return Batch(*fields, weight=weight, demo=demo)

    def sample_store(self, batch_size: int) -> Batch:
        """A batch of the demonstration alone (DQfD's pre-training), marked in ``demo``."""
        return self._draw(batch_size)._replace(demo=np.ones(batch_size, np.float32))

    def _draw(self, k: int) -> Batch:
        """k of the store's transitions, uniformly with replacement (k may exceed the few hundred it holds)."""
        return self.store.gather(self.store.rng.integers(0, len(self.store), size=k))

    def update_priorities(self, abs_td) -> None:
        """The agent's part of each batch drawn since the last call goes on to its buffer; the
        demonstration keeps no priorities. ``abs_td`` has shape (B,), or (K, B) for K batches."""
        own = self._split[0] if self._split else None
        self._split = []
        if own is not None:
            self.agent.update_priorities(abs_td[..., :own])

    def state(self) -> tuple[dict, dict]:
        """The agent's buffer's state, and the store's draws (its transitions are the demonstration's,
        rebuilt by :func:`fill_store`)."""
        arrays, meta = self.agent.state()
        return arrays, {**meta, "demo_rng": self.store.rng.bit_generator.state}

    def load_state(self, arrays: dict, meta: dict) -> None:
        meta = dict(meta)
        if "demo_rng" not in meta:
            raise ValueError("holds a replay buffer without a demonstration, the config asks for one")
        self.store.rng.bit_generator.state = meta.pop("demo_rng")
        self.agent.load_state(arrays, meta)
