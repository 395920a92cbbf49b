"""Epsilon-greedy action selection and the epsilon schedules (paper section 3.7)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jax_mario.learner.networks import QNetwork, init_params
from jax_mario.learner.policy import make_policy, make_stepped_policy
from jax_mario.learner.schedules import linear_epsilon, make_schedule, paper_epsilon

# A tiny Q-function for the statistics: every state has the same Q-values, argmax 2.
FIXED_Q = jnp.array([0.1, -1.0, 3.0, 0.5])
fixed_q = lambda params, obs: jnp.broadcast_to(params, (obs.shape[0], params.shape[0]))


def test_epsilon_zero_is_the_argmax_of_the_network():
    params = init_params(jax.random.key(0), 5)
    obs = jax.random.randint(jax.random.key(1), (16, 4, 84, 84), 0, 256).astype(jnp.uint8)
    act = make_policy(QNetwork(5).apply)
    actions = act(params, obs, 0.0, jax.random.key(2))
    np.testing.assert_array_equal(actions, jnp.argmax(QNetwork(5).apply(params, obs), -1))
    assert actions.shape == (16,)


def test_epsilon_one_is_uniform():
    n, a = 40_000, 4
    actions = np.asarray(make_policy(fixed_q)(FIXED_Q, jnp.zeros((n, 1)), 1.0, jax.random.key(0)))
    counts = np.bincount(actions, minlength=a)
    # chi-square with 3 degrees of freedom: 16.27 is its 0.999 quantile
    chi2 = ((counts - n / a) ** 2 / (n / a)).sum()
    assert chi2 < 16.27, counts


def test_epsilon_mixes_greedy_and_random():
    n, eps = 40_000, 0.3
    actions = np.asarray(make_policy(fixed_q)(FIXED_Q, jnp.zeros((n, 1)), eps, jax.random.key(1)))
    # a random draw hits the greedy action 1/4 of the time
    off_greedy = (actions != 2).mean()
    expected = eps * 3 / 4
    assert abs(off_greedy - expected) < 4 * np.sqrt(expected * (1 - expected) / n)


def test_keys_decide_the_draw():
    act = make_policy(fixed_q)
    obs = jnp.zeros((256, 1))
    a1, a2, a3 = (act(FIXED_Q, obs, 1.0, jax.random.key(k)) for k in (5, 5, 6))
    assert jnp.array_equal(a1, a2) and not jnp.array_equal(a1, a3)


def test_the_stepped_policy_draws_with_the_folded_key():
    act, stepped = make_policy(fixed_q), make_stepped_policy(fixed_q)
    obs, key = jnp.zeros((256, 1)), jax.random.key(7)
    for step in (0, 1, 12345):
        expected = act(FIXED_Q, obs, 0.5, jax.random.fold_in(key, step))
        assert jnp.array_equal(stepped(FIXED_Q, obs, 0.5, key, step), expected)
    assert not jnp.array_equal(stepped(FIXED_Q, obs, 0.5, key, 1), stepped(FIXED_Q, obs, 0.5, key, 2))


def test_paper_schedule():
    assert paper_epsilon(0) == 1.0
    assert paper_epsilon(1) == pytest.approx(0.99)
    assert paper_epsilon(100) == pytest.approx(0.366032, rel=1e-5)
    assert paper_epsilon(389) == pytest.approx(0.020049, rel=1e-4)  # the last step above the floor
    assert paper_epsilon(390) == 0.02
    assert paper_epsilon(10**6) == 0.02


def test_linear_schedule():
    values = [linear_epsilon(t, start=1.0, end=0.1, steps=100) for t in (0, 25, 50, 100, 1000)]
    np.testing.assert_allclose(values, [1.0, 0.775, 0.55, 0.1, 0.1])
    sched = make_schedule("linear", start=0.5, end=0.0, steps=10)
    assert sched(5) == pytest.approx(0.25)


def test_unknown_schedule():
    with pytest.raises(ValueError, match="'paper', 'linear'"):
        make_schedule("cosine")
