"""Epsilon-greedy exploration (paper section 3.7): the jitted policies the loop and evaluation act with.

Epsilon itself comes from a schedule (jax_mario.learner.schedules, plain Python).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp


def make_policy(apply_fn: Callable) -> Callable:
    """A jitted epsilon-greedy policy ``(params, obs, epsilon, key) -> actions``, batched over envs.

    With probability epsilon an env's action is uniform over all actions, else the
    argmax of ``apply_fn(params, obs)``; each env draws independently.
    """

    @jax.jit
    def act(params, obs: jax.Array, epsilon: float, key: jax.Array) -> jax.Array:
        q = apply_fn(params, obs)
        explore_key, action_key = jax.random.split(key)
        random_actions = jax.random.randint(action_key, q.shape[:1], 0, q.shape[-1])
        explore = jax.random.uniform(explore_key, q.shape[:1]) < epsilon
        return jnp.where(explore, random_actions, jnp.argmax(q, axis=-1))

    return act


def make_stepped_policy(apply_fn: Callable) -> Callable:
    """``(params, obs, epsilon, key, step) -> actions``: :func:`make_policy`'s draws with the key
    ``fold_in(key, step)``, folded inside the same jitted call: one dispatch per agent step.

    Runs on the device its params and key are on.
    """
    act = make_policy(apply_fn)
    return jax.jit(lambda params, obs, epsilon, key, step: act(params, obs, epsilon, jax.random.fold_in(key, step)))
