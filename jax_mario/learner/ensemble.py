"""Snapshot ensembles: act on the mean of several params' Q-values (``bin/evaluate.py --ensemble``).

One run's evaluations during training (jax_mario.training.evaluation) keep params whose greedy episode
cleared the level, and the greedy policy of a DQN changes in many states within a few updates
(policy churn, Schaul et al. 2022): snapshots a few evaluations apart that all clear 1-1 each fail
somewhere else under exploration. Averaging Q-estimates cuts their variance (Averaged-DQN,
Anschel et al. 2017, averages the K previous networks' estimates for its target); here the
average chooses the action, over snapshots of one training run as Huang et al. (2017, "Snapshot
Ensembles: Train 1, Get M for Free") combine theirs:

    Q_ens(s, a) = (1 / K) sum_k Q(s, a; theta_k).

A stack is an ordinary params pytree with a leading axis of K on every array, so one msgpack
file (``bin/export.py --ensemble``) holds it and any flax user can restore it; every function
that plays params (jax_mario.playback.episodes, the evaluation players, the perturbation probe) takes
either through :func:`q_values`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp

from jax_mario.learner.networks import NATURE, Head, head_of, q_network, stacked_members


def stack(members: Sequence) -> dict:
    """K params pytrees of one head and action count as one stack (a leading axis of K).

    ValueError, naming the first that differs, when the members are not all the same network.
    """
    if len(members) < 1:
        raise ValueError("an ensemble needs at least one member")
    first = head_of(members[0])
    for i, member in enumerate(members, start=1):
        if stacked_members(member):
            raise ValueError(f"member {i} is itself a stack")
        if head_of(member) != first:
            raise ValueError(f"member {i} is not the same network as member 1 ({_describe(head_of(member))} "
                             f"against {_describe(first)})")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *members)


def unstack(params) -> list:
    """The members of a stack, in order (one params pytree: itself alone)."""
    k = stacked_members(params)
    return [params] if k == 0 else [jax.tree.map(lambda x, i=i: x[i], params) for i in range(k)]


def mean_q(apply_fn):
    """``(stack, obs) -> Q_ens``: the members' Q-values (K, N, n) from one vmapped call, averaged over K."""
    return lambda stacked, obs: jnp.mean(jax.vmap(apply_fn, in_axes=(0, None))(stacked, obs), axis=0)


def q_values(params, obs):
    """Q-values (N, n) of ``params``, one network's or a stack's, whichever they are: read from their
    layer names and shapes, so under jit the choice is made once, when it traces."""
    return q_function(params)(params, obs)


def q_function(params):
    """The pure ``(params, obs) -> Q`` that plays ``params``: the Q-network of their head (Nature CNN or
    dueling), or for a stack the mean over its members. The same function object for every params of one
    kind, so a jit of it traces once."""
    return _q_function(head_of(params), stacked_members(params) > 0)


@functools.lru_cache(maxsize=None)
def _q_function(head: Head, stacked: bool):
    apply_fn = q_network(*head).apply
    return mean_q(apply_fn) if stacked else apply_fn


def _describe(head: Head) -> str:
    size = "" if head.features == NATURE else f", features {head.features}"
    return f"{'dueling' if head.dueling else 'plain'} head, {head.num_actions} actions{size}"
