"""Network, targets, loss and the jitted update (paper sections 3.3, 3.5-3.7), on values."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rlax
from td_cases import random_td_case

from jax_mario.learner.networks import FEATURES, QNetwork, init_params, num_params
from jax_mario.learner.updates import bootstrap_target, create_state, huber, update
from jax_mario.replay.batch import Batch

ONLINE = jnp.array([[1.0, 5.0, 2.0], [3.0, 0.0, 1.0]])
TARGET = jnp.array([[4.0, 2.0, 6.0], [0.0, 7.0, 1.0]])
REWARD = jnp.array([1.0, -1.0])


# -- the network ----------------------------------------------------------------------


def reference_forward(params, obs):
    """The Nature CNN written with lax convolutions in NCHW, the PyTorch layout."""
    p = params["params"]
    x = obs.astype(jnp.float32) / 255.0
    for name, stride in (("Conv_0", 4), ("Conv_1", 2), ("Conv_2", 1)):
        x = jax.lax.conv_general_dilated(
            x, p[name]["kernel"], (stride, stride), "VALID", dimension_numbers=("NCHW", "HWIO", "NCHW")
        )
        x = jax.nn.relu(x + p[name]["bias"][None, :, None, None])
    x = jnp.transpose(x, (0, 2, 3, 1)).reshape(x.shape[0], -1)
    x = jax.nn.relu(x @ p["Dense_0"]["kernel"] + p["Dense_0"]["bias"])
    return x @ p["Dense_1"]["kernel"] + p["Dense_1"]["bias"]


def test_network_shapes_count_and_forward():
    params = init_params(jax.random.key(0), 5)
    assert num_params(params) == 1_686_693
    shapes = {k: v["kernel"].shape for k, v in params["params"].items()}
    assert shapes == {
        "Conv_0": (8, 8, 4, 32), "Conv_1": (4, 4, 32, 64), "Conv_2": (3, 3, 64, 64),
        "Dense_0": (7 * 7 * 64, 512), "Dense_1": (512, 5),
    }
    obs = jax.random.randint(jax.random.key(1), (3, 4, 84, 84), 0, 256).astype(jnp.uint8)
    q = QNetwork(5).apply(params, obs)
    assert q.shape == (3, 5) and q.dtype == jnp.float32
    np.testing.assert_allclose(q, reference_forward(params, obs), rtol=1e-4, atol=1e-5)


def test_he_initialisation():
    p = init_params(jax.random.key(0), 5)["params"]
    fan_in = 8 * 8 * 4
    assert abs(float(p["Conv_0"]["kernel"].std()) / np.sqrt(2 / fan_in) - 1) < 0.05
    assert abs(float(p["Dense_0"]["kernel"].std()) / np.sqrt(2 / 3136) - 1) < 0.02
    assert all((layer["bias"] == 0).all() for layer in p.values())


def test_seeds_give_different_params_and_the_same_seed_the_same():
    a, b, c = (init_params(jax.random.key(s), 5) for s in (0, 1, 0))
    assert any(not jnp.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    assert all(jnp.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(c)))


# -- targets ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "done, double, expected",
    [
        # max over the target network: 1 + 0.9 * 6 ; -1 + 0.9 * 7
        ([0.0, 0.0], False, [6.4, 5.3]),
        # online argmax (1, 0) evaluated by the target network: 1 + 0.9 * 2 ; -1 + 0.9 * 0
        ([0.0, 0.0], True, [2.8, -1.0]),
        # a terminal transition bootstraps nothing
        ([0.0, 1.0], False, [6.4, -1.0]),
        ([1.0, 0.0], True, [1.0, -1.0]),
    ],
)
def test_bootstrap_target_by_hand(done, double, expected):
    y = bootstrap_target(ONLINE, TARGET, REWARD, jnp.array(done), 0.9, double)
    np.testing.assert_allclose(y, expected, rtol=1e-6)


def test_algorithm_1_bootstraps_from_the_online_network():
    # Both arrays from the online params: 1 + 0.9 * 5 ; -1 + 0.9 * 3
    for double in (False, True):
        y = bootstrap_target(ONLINE, ONLINE, REWARD, jnp.zeros(2), 0.9, double)
        np.testing.assert_allclose(y, [5.5, 1.7], rtol=1e-6)


def test_bootstrap_target_against_rlax():
    q_tm1, action, reward, done, q_online, q_target = random_td_case(3)
    q_taken = q_tm1[jnp.arange(len(action)), action]
    discount = 0.9 * (1.0 - done)

    td = jax.vmap(rlax.q_learning)(q_tm1, action, reward, discount, q_target)
    y = bootstrap_target(q_online, q_target, reward, done, 0.9, double=False)
    np.testing.assert_allclose(y, td + q_taken, rtol=1e-5, atol=1e-6)

    td = jax.vmap(rlax.double_q_learning)(q_tm1, action, reward, discount, q_target, q_online)
    y = bootstrap_target(q_online, q_target, reward, done, 0.9, double=True)
    np.testing.assert_allclose(y, td + q_taken, rtol=1e-5, atol=1e-6)
    # the case matters: the two targets differ on this data
    assert not np.allclose(y, bootstrap_target(q_online, q_target, reward, done, 0.9, False))


@pytest.mark.parametrize(
    "error, delta, expected",
    [(0.5, 1.0, 0.125), (-0.5, 1.0, 0.125), (1.0, 1.0, 0.5), (3.0, 1.0, 2.5), (-2.0, 1.0, 1.5),
     (3.0, 2.0, 4.0), (1.5, 2.0, 1.125)],
)
def test_huber_is_equation_1(error, delta, expected):
    assert float(huber(jnp.array(error), delta)) == pytest.approx(expected)
    assert float(huber(jnp.array(error), delta)) == pytest.approx(float(rlax.huber_loss(error, delta)))


# -- the update -------------------------------------------------------------------------


def fixed_batch(seed=0, B=32):
    r = np.random.default_rng(seed)
    return Batch(
        obs=jnp.asarray(r.integers(0, 256, (B, 4, 84, 84), dtype=np.uint8)),
        action=jnp.asarray(r.integers(0, 5, B, dtype=np.int32)),
        reward=jnp.asarray(r.normal(size=B).astype(np.float32)),
        next_obs=jnp.asarray(r.integers(0, 256, (B, 4, 84, 84), dtype=np.uint8)),
        done=jnp.asarray((r.random(B) < 0.1).astype(np.float32)),
        horizon=jnp.ones(B, jnp.int32),
    )


def same(a, b) -> bool:
    return all(jnp.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


@pytest.mark.parametrize("variant", ["dqn", "dqn-target", "ddqn"])
def test_update_lowers_the_loss_and_moves_only_online_params(variant):
    # The small network: the optimiser's bookkeeping, not the CNN (test_learning trains the paper's).
    state = create_state(jax.random.key(0), 5, variant=variant, features=FEATURES["small"])
    init_target = state.target_params
    batch = fixed_batch()
    losses = []
    for _ in range(100):
        state, m = update(state, batch)
        losses.append(float(m["loss"]))
    assert np.isfinite(losses).all()
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:3]), losses[::10]
    assert int(state.step) == 100
    assert not same(state.params, init_target)
    assert same(state.target_params, init_target)  # C = 5000: no copy yet


def test_target_params_change_exactly_at_multiples_of_c():
    state = create_state(jax.random.key(0), 5, variant="ddqn", target_every=3)
    batch = fixed_batch()
    copied = state.target_params
    for n in range(1, 8):
        previous_target = state.target_params
        state, _ = update(state, batch)
        if n % 3 == 0:
            assert same(state.target_params, state.params) and not same(state.target_params, previous_target)
            copied = state.target_params
        else:
            assert same(state.target_params, copied) and not same(state.target_params, state.params)


def test_metrics_are_the_loss_of_the_batch():
    state = create_state(jax.random.key(0), 5, variant="dqn-target")
    batch = fixed_batch(seed=1)
    _, m = update(state, batch)
    q = QNetwork(5).apply(state.params, batch.obs)[jnp.arange(32), batch.action]
    y = batch.reward + 0.9 * (1 - batch.done) * QNetwork(5).apply(state.target_params, batch.next_obs).max(-1)
    e = np.asarray(q - y)
    expected = np.where(np.abs(e) <= 1, 0.5 * e**2, np.abs(e) - 0.5).mean()
    assert float(m["loss"]) == pytest.approx(expected, rel=1e-5)
    assert float(m["q_mean"]) == pytest.approx(float(q.mean()), rel=1e-5, abs=1e-6)
    assert float(m["td_abs"]) == pytest.approx(float(np.abs(e).mean()), rel=1e-5)


def test_update_is_pure():
    state = create_state(jax.random.key(0), 5, variant="ddqn")
    batch = fixed_batch()
    params_before = jax.tree.map(np.array, state.params)
    obs_before = np.array(batch.obs)
    s1, m1 = update(state, batch)
    s2, m2 = update(state, batch)
    assert same(s1, s2) and same(m1, m2)  # bit-identical
    assert same(state.params, params_before) and int(state.step) == 0  # the input is untouched
    assert np.array_equal(batch.obs, obs_before)


def test_unknown_variant():
    with pytest.raises(ValueError, match="'dqn', 'dqn-target', 'ddqn'"):
        create_state(jax.random.key(0), 5, variant="double")


def test_n_step_horizon_discounts_the_bootstrap():
    state = create_state(jax.random.key(0), 5, variant="dqn-target")
    batch = fixed_batch(seed=2)._replace(horizon=jnp.full(32, 3, jnp.int32), done=jnp.zeros(32))
    _, m = update(state, batch)
    q = QNetwork(5).apply(state.params, batch.obs)[jnp.arange(32), batch.action]
    y = batch.reward + 0.9**3 * QNetwork(5).apply(state.target_params, batch.next_obs).max(-1)
    assert float(m["td_abs"]) == pytest.approx(float(jnp.abs(y - q).mean()), rel=1e-5)


def test_update_many_equals_sequential_updates():
    from jax_mario.learner.updates import update_many

    state = create_state(jax.random.key(0), 5, variant="ddqn", target_every=2)
    batches = [fixed_batch(seed=s) for s in range(3)]
    s_seq, losses = state, []
    for b in batches:
        s_seq, m = update(s_seq, b)
        losses.append(float(m["loss"]))
    s_scan, m_scan = update_many(state, jax.tree.map(lambda *x: jnp.stack(x), *batches))
    assert int(s_scan.step) == 3 and m_scan["loss"].shape == (3,)
    np.testing.assert_allclose(m_scan["loss"], losses, rtol=1e-5)
    for x, y in zip(jax.tree.leaves(s_seq), jax.tree.leaves(s_scan)):
        np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-6)  # target copy at update 2 included


def test_stack_puts_k_batches_on_a_leading_axis_and_keeps_none_fields():
    from jax_mario.replay.batch import stack

    def host(seed, weight):
        b = fixed_batch(seed=seed, B=2)._asdict()
        return Batch(**{k: np.asarray(v) for k, v in b.items() if v is not None}, weight=weight)

    plain = stack([host(0, None), host(1, None), host(2, None)])
    assert plain.weight is None and plain.demo is None and plain.obs.shape == (3, 2, 4, 84, 84)
    np.testing.assert_array_equal(plain.action[1], host(1, None).action)
    np.testing.assert_array_equal(plain.reward[:, 0], [host(s, None).reward[0] for s in range(3)])
    weighted = stack([host(0, np.array([0.5, 1.0], np.float32)), host(1, np.array([0.25, 2.0], np.float32))])
    np.testing.assert_array_equal(weighted.weight, [[0.5, 1.0], [0.25, 2.0]])
