"""--target-epsilon: Expected Sarsa's bootstrap on the epsilon-greedy policy's value (van Seijen et al. 2009).

By hand, against rlax's expected_sarsa with rlax's own epsilon-greedy probabilities, in the jitted
update through a state's setting, and through bin/train.py: an exact resume and refused values.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rlax
from td_cases import random_batch, random_td_case

from jax_mario.learner.networks import FEATURES
from jax_mario.learner.updates import bootstrap_target, create_state, td_targets

ONLINE = jnp.array([[1.0, 5.0, 2.0], [3.0, 0.0, 1.0]])
TARGET = jnp.array([[4.0, 2.0, 6.0], [0.0, 7.0, 1.0]])
REWARD = jnp.array([1.0, -1.0])
DONE = jnp.array([0.0, 1.0])


def test_by_hand_double_and_plain():
    """epsilon 0.3: V = 0.7 Q[a*] + 0.3 mean Q. Double: a* = 1 by the online row [1, 5, 2], so
    V = 0.7 x 2 + 0.3 x 4 = 2.6 and y = 1 + 0.9 x 2.6 = 3.34; plain: a* = 2 by the target row,
    V = 0.7 x 6 + 1.2 = 5.4, y = 5.86. The second row is terminal: y = r = -1 in both."""
    y = bootstrap_target(ONLINE, TARGET, REWARD, DONE, 0.9, double=True, epsilon=0.3)
    np.testing.assert_allclose(y, [3.34, -1.0], rtol=1e-6)
    y = bootstrap_target(ONLINE, TARGET, REWARD, DONE, 0.9, double=False, epsilon=0.3)
    np.testing.assert_allclose(y, [5.86, -1.0], rtol=1e-6)


def test_epsilon_0_is_the_papers_max_bit_for_bit():
    for double in (False, True):
        a = bootstrap_target(ONLINE, TARGET, REWARD, DONE, 0.9, double)
        b = bootstrap_target(ONLINE, TARGET, REWARD, DONE, 0.9, double, epsilon=0.0)
        assert np.array_equal(a, b)


def test_a_fatal_action_makes_the_greedy_best_state_worse_than_a_safe_one():
    """The point of the lever, the cliff walk in two next states: s1's best action is worth 10 and
    another -20 (a fall), s2's actions are all worth 8. The max prefers s1 (10 > 8); under epsilon 0.2
    s1 is worth 0.8 x 10 + 0.2 x (-5) = 7 < 8, so the target prefers the safe state."""
    q = jnp.array([[10.0, -20.0], [8.0, 8.0]])
    zero = jnp.zeros(2)
    greedy = bootstrap_target(q, q, zero, zero, 1.0, double=False)
    played = bootstrap_target(q, q, zero, zero, 1.0, double=False, epsilon=0.2)
    np.testing.assert_allclose(greedy, [10.0, 8.0])
    np.testing.assert_allclose(played, [7.0, 8.0], rtol=1e-6)


@pytest.mark.parametrize("epsilon", [0.02, 0.1, 0.5])
@pytest.mark.parametrize("double", [False, True])
def test_against_rlax_expected_sarsa(epsilon, double):
    """rlax.expected_sarsa(q_tm1, a, r, discount, q_t, probs): its target r + discount sum_a probs q_t,
    with the probabilities of rlax.epsilon_greedy around the choosing network's Q (the online one for
    double Q-learning) and q_t the evaluating network's."""
    q_tm1, action, reward, done, q_online, q_target = random_td_case(7)
    probs = rlax.epsilon_greedy(epsilon).probs(q_online if double else q_target)
    td = jax.vmap(rlax.expected_sarsa)(q_tm1, action, reward, 0.9 * (1.0 - done), q_target, probs)
    y = bootstrap_target(q_online, q_target, reward, done, 0.9, double, epsilon=epsilon)
    np.testing.assert_allclose(y, td + q_tm1[jnp.arange(len(action)), action], rtol=1e-5, atol=1e-5)
    assert not np.allclose(y, bootstrap_target(q_online, q_target, reward, done, 0.9, double))


def test_the_state_carries_it_into_the_update():
    """A ddqn learner of target_epsilon 0.25 (3-step transitions): y = r + 0.9^3 V(s') with V from the
    online network's choice and the target network's values, computed here from its apply_fn."""
    state = create_state(jax.random.key(0), 5, "ddqn", target_epsilon=0.25, features=FEATURES["small"])
    state = state.replace(target_params=create_state(jax.random.key(1), 5, features=FEATURES["small"]).params)
    batch = random_batch(0, horizon=3)
    online, target = state.apply_fn(state.params, batch.next_obs), state.apply_fn(state.target_params, batch.next_obs)
    chosen = target[jnp.arange(8), online.argmax(-1)]
    want = batch.reward + 0.9 ** 3 * (0.75 * chosen + 0.25 * target.mean(-1))
    np.testing.assert_allclose(td_targets(state, batch), want, rtol=1e-5, atol=1e-6)
    plain = create_state(jax.random.key(0), 5, "ddqn", features=FEATURES["small"]).replace(
        target_params=state.target_params)
    assert not np.allclose(td_targets(plain, batch), want)


def test_a_run_with_it_resumes_exactly(tmp_path):
    from runs import resumed_equals_one_go

    resumed_equals_one_go(tmp_path, ["--env", "corridor", "--target-epsilon", "0.1"], total=240)


@pytest.mark.parametrize("bad", ["1", "-0.1", "1.5"])
def test_values_outside_0_1_are_refused_in_one_line(bad, capsys):
    from runs import refused

    assert "invalid --target-epsilon: must be in [0, 1)" in refused(["--target-epsilon", bad], capsys)
