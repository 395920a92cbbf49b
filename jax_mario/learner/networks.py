"""The paper's Q-network (section 3.3): the Nature CNN of Mnih et al. (2015), and a dueling head.

conv 32 8x8 /4 -> conv 64 4x4 /2 -> conv 64 3x3 /1 -> dense 512 -> dense n_actions,
ReLU between, He (Kaiming) initialisation as the paper's Algorithm 1, line 1.
``QNetwork(n).apply(params, obs)`` is a pure function of a plain params pytree.

Opt-in (``--dueling``): the dueling head of Wang et al. (2016), "Dueling Network
Architectures for Deep Reinforcement Learning". After the same three convolutions, a
value stream dense 512 -> dense 1 and an advantage stream dense 512 -> dense n, joined
by their equation (9): Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a').
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

OBS_SHAPE = (4, 84, 84)
NATURE = (32, 64, 64, 512)  # Mnih et al. (2015): the three convolutions' filters, the hidden layer's units
# The sizes by name (jax_mario.config.NETWORKS, which must match): the paper's, and a few filters for the
# tests whose point is bookkeeping, not learning (as Dopamine's tests inject a small network).
FEATURES = {"nature": NATURE, "small": (4, 8, 8, 32)}


def combine_streams(value: jax.Array, advantage: jax.Array) -> jax.Array:
    """Wang et al. (2016), equation (9): Q = V + A - mean_a A, for V (N, 1) and A (N, n).

    Subtracting the mean makes V and A identifiable (Q alone does not fix them); the mean
    rather than the max of equation (8) is what Wang et al. trained with, for stability.
    """
    return value + advantage - advantage.mean(axis=-1, keepdims=True)


class QNetwork(nn.Module):
    """Q-values (N, num_actions) of uint8 frame stacks (N, 4, 84, 84), scaled to [0, 1] inside.

    ``dueling=False`` is the paper's head (params Conv_0-2, Dense_0, Dense_1); ``dueling=True``
    the head of Wang et al. (2016), equation (9) (Conv_0-2, value_hidden, value, advantage_hidden,
    advantage). The dueling layers have names of their own, so a params pytree says which head it
    is (:func:`head_of`).
    """

    num_actions: int
    dueling: bool = False
    features: tuple = NATURE  # filters of the three convolutions, units of the hidden layer(s)

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        he = nn.initializers.kaiming_normal()
        # Frames arrive channel first as the environment stacks them; Flax convolves channels last.
        x = jnp.transpose(obs, (0, 2, 3, 1)).astype(jnp.float32) / 255.0
        c1, c2, c3, hidden = self.features
        x = nn.relu(nn.Conv(c1, (8, 8), strides=(4, 4), padding="VALID", kernel_init=he)(x))
        x = nn.relu(nn.Conv(c2, (4, 4), strides=(2, 2), padding="VALID", kernel_init=he)(x))
        x = nn.relu(nn.Conv(c3, (3, 3), strides=(1, 1), padding="VALID", kernel_init=he)(x))
        x = x.reshape((x.shape[0], -1))
        if not self.dueling:
            # Auto-named Dense_0 / Dense_1, as every params file written before the dueling head.
            x = nn.relu(nn.Dense(hidden, kernel_init=he)(x))
            return nn.Dense(self.num_actions, kernel_init=he)(x)
        value = nn.Dense(1, kernel_init=he, name="value")(
            nn.relu(nn.Dense(hidden, kernel_init=he, name="value_hidden")(x)))
        advantage = nn.Dense(self.num_actions, kernel_init=he, name="advantage")(
            nn.relu(nn.Dense(hidden, kernel_init=he, name="advantage_hidden")(x)))
        return combine_streams(value, advantage)


@functools.cache
def _cached_network(num_actions: int, dueling: bool, features: tuple) -> QNetwork:
    return QNetwork(num_actions, dueling, features)


def q_network(num_actions: int, dueling: bool = False, features: tuple = NATURE) -> QNetwork:
    """One QNetwork per (action count, head): its ``apply`` then compares equal across learner
    states, so jitted functions that carry it as a static field are traced once.

    The arguments are normalised first: ``q_network(5)`` and ``q_network(5, dueling=False)``
    must be the same object, since bound methods compare their instance by identity.
    """
    return _cached_network(int(num_actions), bool(dueling), tuple(int(f) for f in features))


def init_params(key: jax.Array, num_actions: int, obs_shape: tuple[int, ...] = OBS_SHAPE, dueling: bool = False,
                features: tuple = NATURE):
    """Fresh params for :class:`QNetwork` from a JAX key.

    1,686,693 numbers for five actions; 3,293,350 with the dueling head (Wang et al. 2016);
    14,873 for the small network's plain head.
    """
    # Eager on purpose: its ops compile once per kernel shape and every network shares them; jitted,
    # each network (head, action count, size) compiled its own init, 6-8 s each (the suite: +150 s).
    return q_network(num_actions, dueling, features).init(key, jnp.zeros((1, *obs_shape), jnp.uint8))


class Head(NamedTuple):
    """Which Q-network a params pytree is for."""

    num_actions: int
    dueling: bool
    features: tuple = NATURE


def head_of(params) -> Head:
    """The head, action count and sizes of a params pytree (``{"params": {...}}``), from its layer names
    and shapes.

    Works on restored state dicts, initialised params and ``jax.eval_shape`` templates alike, and on
    a stack of them (jax_mario.learner.ensemble); raises ValueError when the pytree holds neither head.
    """
    num_actions = int(_output_bias(params).shape[-1])  # ValueError for neither head
    layers = params["params"]
    dueling = "advantage" in layers
    try:
        sizes = [layers[f"Conv_{i}"]["bias"].shape[-1] for i in range(3)]
        sizes.append(layers["value_hidden" if dueling else "Dense_0"]["bias"].shape[-1])
    except (KeyError, TypeError, AttributeError, IndexError):
        raise ValueError("not Q-network params (no params/Conv_0-2 and hidden layer)") from None
    return Head(num_actions, dueling, tuple(int(n) for n in sizes))


def stacked_members(params) -> int:
    """0 for one Q-network's params; K for a stack of K of them (a leading axis on every array,
    jax_mario.learner.ensemble). ValueError when the pytree holds neither head."""
    bias = _output_bias(params)
    return 0 if len(bias.shape) == 1 else int(bias.shape[0])


def _output_bias(params):
    try:
        layers = params["params"]
        return layers["advantage"]["bias"] if "advantage" in layers else layers["Dense_1"]["bias"]
    except (KeyError, TypeError, AttributeError, IndexError):
        raise ValueError("not Q-network params (neither params/Dense_1 nor params/advantage)") from None


def num_params(params) -> int:
    """How many numbers a params pytree holds."""
    return sum(x.size for x in jax.tree.leaves(params))
