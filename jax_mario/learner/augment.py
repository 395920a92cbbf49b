"""Random-shift augmentation (DrQ, Kostrikov, Yarats & Fergus 2021, "Image Augmentation Is All You Need"):
pad each side of the observation by ``pad`` pixels, repeating the border, then crop a random window of
the original size, one offset per sample. The frames of a stack move together: the shift is of the
picture, not of time. On Atari 100k it let DQN generalise over small displacements instead of
memorising exact pixels; here it is the opt-in ``--augment-shift`` of the jitted update, applied to
the states the online network sees and, drawn apart, to the next states the targets see.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def shift_offsets(key: jax.Array, n: int, pad: int) -> jax.Array:
    """(n, 2) integer offsets (rows, columns), each uniform in 0..2 pad: where each crop starts."""
    return jax.random.randint(key, (n, 2), 0, 2 * pad + 1)


def crop_at(obs: jax.Array, offsets: jax.Array, pad: int) -> jax.Array:
    """The (N, C, H, W) stacks ``obs`` padded by ``pad`` with their border pixels and cropped back to
    H x W at ``offsets``; offsets (pad, pad) give ``obs`` itself."""
    n, c, h, w = obs.shape
    padded = jnp.pad(obs, ((0, 0), (0, 0), (pad, pad), (pad, pad)), mode="edge")
    return jax.vmap(lambda image, at: jax.lax.dynamic_slice(image, (0, at[0], at[1]), (c, h, w)))(padded, offsets)


def random_shift(key: jax.Array, obs: jax.Array, pad: int = 4) -> jax.Array:
    """DrQ's random shift of a batch of stacks (N, C, H, W): pad 4 and a random crop, as the paper's Atari setting."""
    return crop_at(obs, shift_offsets(key, obs.shape[0], pad), pad)
