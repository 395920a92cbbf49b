"""The paper's Q-network (section 3.3): the Nature CNN of Mnih et al. (2015).

conv 32 8x8 /4 -> conv 64 4x4 /2 -> conv 64 3x3 /1 -> dense 512 -> dense n_actions,
ReLU between, He (Kaiming) initialisation as the paper's Algorithm 1, line 1.
``QNetwork(n).apply(params, obs)`` is a pure function of a plain params pytree.
"""

from __future__ import annotations

import functools

import flax.linen as nn
import jax
import jax.numpy as jnp

OBS_SHAPE = (4, 84, 84)


class QNetwork(nn.Module):
    """Q-values (N, num_actions) of uint8 frame stacks (N, 4, 84, 84), scaled to [0, 1] inside."""

    num_actions: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        he = nn.initializers.kaiming_normal()
        # Frames arrive channel first as the environment stacks them; Flax convolves channels last.
        x = jnp.transpose(obs, (0, 2, 3, 1)).astype(jnp.float32) / 255.0
        x = nn.relu(nn.Conv(32, (8, 8), strides=(4, 4), padding="VALID", kernel_init=he)(x))
        x = nn.relu(nn.Conv(64, (4, 4), strides=(2, 2), padding="VALID", kernel_init=he)(x))
        x = nn.relu(nn.Conv(64, (3, 3), strides=(1, 1), padding="VALID", kernel_init=he)(x))
        x = x.reshape((x.shape[0], -1))
        x = nn.relu(nn.Dense(512, kernel_init=he)(x))
        return nn.Dense(self.num_actions, kernel_init=he)(x)


@functools.lru_cache(maxsize=None)
def q_network(num_actions: int) -> QNetwork:
    """One QNetwork per action count: its ``apply`` then compares equal across learner states,
    so jitted functions that carry it as a static field are traced once."""
    return QNetwork(num_actions)


def init_params(key: jax.Array, num_actions: int, obs_shape: tuple[int, ...] = OBS_SHAPE):
    """Fresh params for :class:`QNetwork` from a JAX key (1,686,693 numbers for five actions)."""
    return QNetwork(num_actions).init(key, jnp.zeros((1, *obs_shape), jnp.uint8))


def num_params(params) -> int:
    """How many numbers a params pytree holds."""
    return sum(x.size for x in jax.tree.leaves(params))
