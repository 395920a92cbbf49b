"""A batch of transitions, the replay buffers' output and the learner's input.

Apart from the learner so that the host-side replay (replay, frame_replay, priority) imports
no JAX: a buffer hands numpy arrays over, and the jitted update takes them as they are.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Batch(NamedTuple):
    """A batch of transitions (s, a, r, s', done, n): uint8 stacks, int32 actions, float32 rewards and done.

    ``horizon`` is how many rewards ``reward`` sums (n-step returns): the bootstrap is
    discounted by gamma ** horizon. One-step transitions have horizon 1. ``weight`` holds
    importance-sampling weights (prioritized replay) for the Huber loss; None is uniform.
    ``demo`` marks the samples drawn from a demonstration (1.0, else 0.0), the only ones the
    large-margin loss applies to (DQfD); None when no demonstration is replayed.
    The learner's jitted functions receive it as a pytree of arrays.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    horizon: np.ndarray
    weight: np.ndarray | None = None
    demo: np.ndarray | None = None


def stack(batches: list[Batch]) -> Batch:
    """K batches as one, each field on a new leading axis of K: the input of the learner's K updates
    in one jitted call (``update_many``). Uniform batches carry no importance weights: a None field
    stays None."""
    return Batch(*(None if x[0] is None else np.stack(x) for x in zip(*batches)))
