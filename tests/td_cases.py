"""Random learner cases: bootstrap-target arrays for checks against rlax, and batches of random stacks."""

import jax
import jax.numpy as jnp
import numpy as np

from jax_mario.replay.batch import Batch


def random_td_case(seed: int, batch: int = 64, actions: int = 5):
    """(q_tm1, action, reward, done, q_online, q_target), every array drawn from ``seed``; about a
    fifth of the transitions terminal."""
    k = jax.random.split(jax.random.key(seed), 6)
    q_tm1 = jax.random.normal(k[0], (batch, actions))
    action = jax.random.randint(k[1], (batch,), 0, actions)
    reward = jax.random.normal(k[2], (batch,))
    done = (jax.random.uniform(k[3], (batch,)) < 0.2).astype(jnp.float32)
    q_online, q_target = jax.random.normal(k[4], (batch, actions)), jax.random.normal(k[5], (batch, actions))
    return q_tm1, action, reward, done, q_online, q_target


def random_batch(seed: int, batch: int = 8, horizon: int = 1) -> Batch:
    """``batch`` transitions of random (4, 84, 84) stacks, actions of five, normal rewards, none
    terminal, each summing ``horizon`` rewards."""
    r = np.random.default_rng(seed)
    return Batch(obs=jnp.asarray(r.integers(0, 256, (batch, 4, 84, 84), dtype=np.uint8)),
                 action=jnp.asarray(r.integers(0, 5, batch, dtype=np.int32)),
                 reward=jnp.asarray(r.normal(size=batch).astype(np.float32)),
                 next_obs=jnp.asarray(r.integers(0, 256, (batch, 4, 84, 84), dtype=np.uint8)),
                 done=jnp.zeros(batch, jnp.float32), horizon=jnp.full(batch, horizon, jnp.int32))
