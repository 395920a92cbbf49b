"""Epsilon-greedy exploration and its schedules (paper section 3.7).

The paper's code multiplies epsilon by 0.99 after every learning update, with a
floor of 0.02, so exploration is about gone after some 400 updates (two episodes):
``"paper"`` reproduces that; ``"linear"`` is the usual Atari DQN alternative.
"""

from __future__ import annotations

import functools
from typing import Callable

import jax
import jax.numpy as jnp

from jax_mario.config import SCHEDULES


def paper_epsilon(t: int, start: float = 1.0, end: float = 0.02, decay: float = 0.99) -> float:
    """epsilon = max(end, start * decay ** t), t counting learning updates (the paper's code)."""
    return max(end, start * decay**t)


def linear_epsilon(t: int, start: float = 1.0, end: float = 0.02, steps: int = 100_000) -> float:
    """From ``start`` to ``end`` linearly over ``steps`` steps, then ``end`` (Mnih et al. 2015)."""
    return end + (start - end) * max(0.0, 1.0 - t / steps)


def make_schedule(
    name: str, start: float = 1.0, end: float = 0.02, decay: float = 0.99, steps: int = 100_000
) -> Callable[[int], float]:
    """The named schedule as a function of the step."""
    if name == "paper":
        return functools.partial(paper_epsilon, start=start, end=end, decay=decay)
    if name == "linear":
        return functools.partial(linear_epsilon, start=start, end=end, steps=steps)
    raise ValueError(f"unknown epsilon schedule {name!r}: valid choices are {', '.join(map(repr, SCHEDULES))}")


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
