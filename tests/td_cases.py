"""Random bootstrap-target cases for checks against rlax: Q arrays, actions, rewards and terminals."""

import jax
import jax.numpy as jnp


def random_td_case(seed: int, batch: int = 64, actions: int = 5):
    """(q_tm1, action, reward, done, q_online, q_target), every array drawn from ``seed``; about a
    fifth of the transitions terminal."""
    k = jax.random.split(jax.random.key(seed), 6)
    q_tm1 = jax.random.normal(k[0], (batch, actions))
    action = jax.random.randint(k[1], (batch,), 0, actions)
    reward = jax.random.normal(k[2], (batch,))
    done = (jax.random.uniform(k[3], (batch,)) < 0.2).astype(jnp.float32)
    return q_tm1, action, reward, done, jax.random.normal(k[4], (batch, actions)), jax.random.normal(k[5], (batch, actions))
