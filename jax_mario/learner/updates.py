"""The functional learner: targets, the Huber loss and the jitted Adam update (sections 3.5-3.7).

Three variants, one formula. :func:`bootstrap_target` picks the next action with
``next_q_online if double else next_q_target`` and evaluates it with
``next_q_target``; the variants differ only in which params feed the two arrays:

- ``dqn``: both from the online params theta, y = r + g (1 - d) max_a Q(s', a; theta).
  The paper's Algorithm 1: no target network.
- ``dqn-target``: from the target params theta', copied every C updates,
  y = r + g (1 - d) max_a Q(s', a; theta'). Nature DQN (Mnih et al. 2015), and what
  the paper's code ran under the name DDQN.
- ``ddqn``: the online params pick, the target params evaluate,
  y = r + g (1 - d) Q(s', argmax_a Q(s', a; theta); theta'). Double DQN of van Hasselt
  et al. (2015). The paper's printed Algorithm 3 swaps the roles (the target network
  picks, the online network evaluates); we follow van Hasselt et al.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import serialization, struct
from flax.training import train_state

from jax_mario.learner.augment import random_shift
from jax_mario.learner.networks import NATURE, init_params, q_network
from jax_mario.replay.batch import Batch

VARIANTS = ("dqn", "dqn-target", "ddqn")  # jax_mario.config.VARIANTS, which must match (tests/test_config.py)


class LearnerState(train_state.TrainState):
    """Online params, target params, Adam state and the update counter ``step``.

    The hyper-parameters that shape the computation are static fields, so
    :func:`update` takes nothing but the state and a batch.
    """

    target_params: Any
    variant: str = struct.field(pytree_node=False)
    gamma: float = struct.field(pytree_node=False)
    target_every: int = struct.field(pytree_node=False)
    huber_delta: float = struct.field(pytree_node=False)
    margin: float = struct.field(pytree_node=False, default=0.8)
    margin_weight: float = struct.field(pytree_node=False, default=0.0)
    shift: int = struct.field(pytree_node=False, default=0)  # DrQ's random-shift pad in pixels; 0 off
    shift_seed: int = struct.field(pytree_node=False, default=0)
    target_epsilon: float = struct.field(pytree_node=False, default=0.0)  # Expected Sarsa's epsilon; 0: the max
    average_params: Any = None  # the online params' moving average (average_decay > 0), else None
    average_decay: float = struct.field(pytree_node=False, default=0.0)  # average_params' decay; 0: off


def _state_dict(state: LearnerState) -> dict:
    """flax's state dict of a learner, without ``average_params`` when none is kept: the checkpoints of
    runs without ``--average-updates`` stay byte for byte what they were, and older ones load."""
    fields = [f.name for f in dataclasses.fields(state) if f.metadata.get("pytree_node", True)]
    return {name: serialization.to_state_dict(getattr(state, name)) for name in fields
            if not (name == "average_params" and state.average_params is None)}


def _from_state_dict(state: LearnerState, restored: dict) -> LearnerState:
    names = _state_dict(state)  # the template's own fields: a kept average only where it keeps one
    return state.replace(**{name: serialization.from_state_dict(getattr(state, name), restored[name], name=name)
                            for name in names})


serialization.register_serialization_state(LearnerState, _state_dict, _from_state_dict, override=True)


def bootstrap_target(next_q_online, next_q_target, reward, done, gamma, double: bool, epsilon: float = 0.0):
    """y = r + gamma (1 - done) V(s'), V(s') = next_q_target[a*], a* = argmax of next_q_online if double
    else next_q_target.

    Shapes (B, A), (B, A), (B,), (B,). With both Q arrays from the online params this
    is the paper's Algorithm 1, line 10. With ``epsilon`` > 0, V(s') is the value of the
    epsilon-greedy policy around a*, as Expected Sarsa's target (van Seijen et al. 2009):
    V(s') = (1 - epsilon) next_q_target[a*] + epsilon mean_a next_q_target[a]. It learns the values of
    the policy that is played (an evaluation at epsilon 0.02), which pay for states where a random
    action is fatal, where Q-learning's max does not: Sutton & Barto's cliff walk (Example 6.6).
    """
    a_star = jnp.argmax(next_q_online if double else next_q_target, axis=-1)
    next_value = jnp.take_along_axis(next_q_target, a_star[:, None], axis=-1)[:, 0]
    if epsilon:  # a Python float: the paper's target is traced unchanged at 0
        next_value = (1.0 - epsilon) * next_value + epsilon * jnp.mean(next_q_target, axis=-1)
    return reward + gamma * (1.0 - done) * next_value


def huber(td_error, delta: float = 1.0):
    """The paper's equation (1): 0.5 e^2 for |e| <= delta, delta (|e| - delta / 2) otherwise."""
    return optax.huber_loss(td_error, delta=delta)


def large_margin_loss(q_values, demo_actions, margin: float = 0.8):
    """DQfD's supervised loss (Hester et al. 2018, equation 2), per sample:
    J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E), l(a_E, a) = ``margin`` for a != a_E and 0 for a_E.

    Shapes (B, A) and (B,) -> (B,). Zero exactly where the demonstrated action's value leads
    every other action's by at least the margin; never negative (a = a_E is in the max).
    """
    penalty = margin * (1.0 - jax.nn.one_hot(demo_actions, q_values.shape[-1], dtype=q_values.dtype))
    q_demo = jnp.take_along_axis(q_values, demo_actions[:, None].astype(jnp.int32), axis=-1)[:, 0]
    return jnp.max(q_values + penalty, axis=-1) - q_demo


@functools.lru_cache(maxsize=None)
def adam(lr: float) -> optax.GradientTransformation:
    """optax Adam, one object per learning rate so that jitted updates are traced once."""
    return optax.adam(lr)


def create_state(
    key: jax.Array,
    num_actions: int,
    variant: str = "ddqn",
    lr: float = 2.5e-4,
    gamma: float = 0.9,
    target_every: int = 5000,
    huber_delta: float = 1.0,
    dueling: bool = False,
    margin: float = 0.8,
    margin_weight: float = 0.0,
    features: tuple = NATURE,
    shift: int = 0,
    shift_seed: int = 0,
    target_epsilon: float = 0.0,
    average_updates: int = 0,
) -> LearnerState:
    """A fresh learner: He-initialised params from ``key``, target params equal to them, Adam.

    ``dueling`` picks the dueling head of Wang et al. (2016), equation (9), over the paper's; ``features``
    the network's sizes (the Nature CNN's by default, jax_mario.learner.networks.FEATURES).
    ``margin_weight`` > 0 adds :func:`large_margin_loss` on demonstration samples (DQfD). ``shift`` > 0
    trains on DrQ's random shifts of every batch (:func:`augmented`), drawn from ``shift_seed``.
    ``target_epsilon`` > 0 bootstraps on the epsilon-greedy policy's value (:func:`bootstrap_target`).
    ``average_updates`` H > 0 keeps :func:`moving_average` of the online params over about H updates.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}: valid choices are {', '.join(map(repr, VARIANTS))}")
    params = init_params(key, num_actions, dueling=dueling, features=features)
    return LearnerState.create(
        apply_fn=q_network(num_actions, dueling, features).apply,
        params=params,
        tx=adam(lr),
        target_params=params,
        average_params=params if average_updates else None,
        average_decay=average_decay(average_updates),
        variant=variant,
        gamma=gamma,
        target_every=target_every,
        huber_delta=huber_delta,
        margin=margin,
        margin_weight=margin_weight,
        shift=shift,
        shift_seed=shift_seed,
        target_epsilon=target_epsilon,
    )


def average_decay(updates: int) -> float:
    """The decay of a moving average over about ``updates`` updates, 1 - 1 / H (0: none)."""
    return 1.0 - 1.0 / updates if updates else 0.0


def moving_average(average, params, decay: float):
    """Polyak averaging of the iterates (Polyak & Juditsky 1992), exponentially weighted:
    average <- decay average + (1 - decay) params, after every update. In deep RL the average
    of recent weights plays a steadier policy than the last iterate (Nikishin et al. 2018, "Improving
    Stability in Deep Reinforcement Learning with Weight Averaging"), where a DQN's greedy policy
    otherwise changes in many states within a few updates (policy churn, Schaul et al. 2022)."""
    return optax.incremental_update(params, average, 1.0 - decay)


def td_targets(state: LearnerState, batch: Batch) -> jax.Array:
    """The variant's bootstrap targets y for a batch (no gradient flows through them)."""
    online = state.params
    evaluator = online if state.variant == "dqn" else state.target_params
    next_q_target = state.apply_fn(evaluator, batch.next_obs)
    double = state.variant == "ddqn"
    next_q_online = state.apply_fn(online, batch.next_obs) if double else next_q_target
    gamma = state.gamma ** batch.horizon
    y = bootstrap_target(next_q_online, next_q_target, batch.reward, batch.done, gamma, double,
                         state.target_epsilon)
    return jax.lax.stop_gradient(y)


def loss_fn(params, state: LearnerState, batch: Batch, y: jax.Array):
    """Mean Huber loss of Q(s, a; params) against the targets y, and the taken actions' Q.

    With importance weights w (Schaul et al. 2016, Algorithm 1, line 12) the mean is of
    w_i times each sample's loss; without them, of the losses alone (the paper). With a
    ``margin_weight`` and demonstration samples (``batch.demo``), DQfD's J = J_DQ + lambda J_E:
    the large-margin loss of the demonstration samples, summed and divided by the batch size
    (zero for the agent's own samples), the demonstrated action being the one taken.
    """
    q = state.apply_fn(params, batch.obs)
    q_taken = jnp.take_along_axis(q, batch.action[:, None].astype(jnp.int32), axis=-1)[:, 0]
    losses = huber(q_taken - y, state.huber_delta)
    if batch.weight is not None:
        losses = batch.weight * losses
    if state.margin_weight > 0 and batch.demo is not None:
        losses = losses + state.margin_weight * batch.demo * large_margin_loss(q, batch.action, state.margin)
    return losses.mean(), q_taken


def augmented(state: LearnerState, batch: Batch) -> Batch:
    """The batch an update trains on: itself, or with ``state.shift`` its states and next states each
    shifted at random (DrQ, Kostrikov et al. 2021: the online and the target networks both see shifted
    pictures, drawn apart). The draws are a function of the seed and the update count, so a resumed
    run draws what it would have."""
    if not state.shift:
        return batch
    key = jax.random.fold_in(jax.random.key(state.shift_seed), state.step)
    online, target = jax.random.split(key)
    return batch._replace(obs=random_shift(online, batch.obs, state.shift),
                          next_obs=random_shift(target, batch.next_obs, state.shift))


@jax.jit
def update(state: LearnerState, batch: Batch) -> tuple[LearnerState, dict]:
    """One Adam step on the Huber loss of a batch; the target params follow every C updates.

    After the n-th update, if n is a multiple of ``target_every``, the target params
    are the online params just produced (variants with a target network).
    Metrics: loss, mean Q of the taken actions, mean |TD error|, gradient norm, and each
    sample's |TD error| (``abs_td``, shape (B,): the new priorities of prioritized replay).
    """
    batch = augmented(state, batch)
    y = td_targets(state, batch)
    (loss, q_taken), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params, state, batch, y)
    new = state.apply_gradients(grads=grads)
    if state.variant != "dqn":
        new = new.replace(
            target_params=optax.periodic_update(new.params, state.target_params, new.step, state.target_every)
        )
    if state.average_params is not None:
        new = new.replace(average_params=moving_average(state.average_params, new.params, state.average_decay))
    abs_td = jnp.abs(y - q_taken)
    metrics = {
        "loss": loss,
        "q_mean": q_taken.mean(),
        "td_abs": abs_td.mean(),
        "grad_norm": optax.tree.norm(grads),
        "abs_td": abs_td,
    }
    return new, metrics


@jax.jit
def update_many(state: LearnerState, batches: Batch) -> tuple[LearnerState, dict]:
    """K updates in one jitted call (``jax.lax.scan`` over batches stacked on a leading K axis).

    The same K sequential :func:`update` steps, without K round trips of Python
    dispatch; metrics come back stacked, one row per update. The loop is unrolled:
    XLA:CPU runs the convolutions inside a rolled while loop about 12x slower.
    """
    return jax.lax.scan(update, state, batches, unroll=True)


def pretrain(state: LearnerState, sample, batch_size: int, updates: int) -> tuple[LearnerState, float]:
    """DQfD's pre-training phase (Hester et al. 2018, Algorithm 1, lines 2-5): ``updates`` updates on
    batches ``sample(batch_size)`` of the demonstration alone, before any interaction; the state and
    the last update's loss."""
    loss = float("nan")
    for _ in range(updates):
        state, metrics = update(state, sample(batch_size))
        loss = metrics["loss"]
    return state, float(loss)
