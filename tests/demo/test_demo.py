"""The demonstration (jax_mario.demo.search) and DQfD's large-margin loss (jax_mario.learner.updates)."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jax_mario.config import Config
from jax_mario.demo import cache, search
from jax_mario.envs.mario import ACTION_SETS, make_env
from jax_mario.learner.updates import (
    create_state,
    huber,
    large_margin_loss,
    loss_fn,
    td_targets,
)
from jax_mario.presets import apply_preset
from jax_mario.replay.batch import Batch
from jax_mario.replay.demonstration import fill_store
from jax_mario.training.build import make_environment


@pytest.mark.parametrize("q, a, want", [
    ([1.0, 2.0, 3.0], 2, 0.0),          # the argmax, ahead of the next by 1 > margin
    ([3.0, 0.0, 0.0], 0, 0.0),
    ([0.5, 0.2, 0.9], 1, 1.5),          # max(0.5 + 0.8, 0.2, 0.9 + 0.8) - 0.2
    ([1.0, 1.5], 1, 0.3),               # the argmax, but within the margin: max(1.8, 1.5) - 1.5
    ([2.0, 2.0, 2.0, 2.0, 2.0], 4, 0.8),  # a tie: every other action plus the margin
])
def test_large_margin_loss_by_hand(q, a, want):
    got = large_margin_loss(jnp.array([q]), jnp.array([a]), 0.8)
    assert got.shape == (1,) and float(got[0]) == pytest.approx(want, abs=1e-6)


def test_large_margin_loss_is_batched_and_scales_with_the_margin():
    q = jnp.array([[0.5, 0.2, 0.9], [1.0, 1.5, -1.0]])
    np.testing.assert_allclose(large_margin_loss(q, jnp.array([1, 1]), 0.8), [1.5, 0.3], atol=1e-6)
    np.testing.assert_allclose(large_margin_loss(q, jnp.array([1, 1]), 0.0), [0.7, 0.0], atol=1e-6)


def test_the_margin_applies_to_demonstration_samples_only():
    state = create_state(jax.random.key(0), 5, margin=0.8, margin_weight=0.5)
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 255, (4, 4, 84, 84), dtype=np.uint8)
    batch = Batch(obs, np.array([0, 1, 2, 3], np.int32), np.ones(4, np.float32), obs[::-1].copy(),
                  np.zeros(4, np.float32), np.ones(4, np.int32), None, np.array([1, 0, 1, 0], np.float32))
    y = td_targets(state, batch)
    loss, q_taken = loss_fn(state.params, state, batch, y)
    q = np.asarray(state.apply_fn(state.params, obs))
    by_hand = []
    for i in range(4):
        h = float(huber(q[i, batch.action[i]] - float(y[i]), 1.0))
        others = [q[i, a] + (0.8 if a != batch.action[i] else 0.0) for a in range(5)]
        by_hand.append(h + 0.5 * batch.demo[i] * (max(others) - q[i, batch.action[i]]))
    assert float(loss) == pytest.approx(np.mean(by_hand), rel=1e-5)
    # No weight, or no demonstration samples: the paper's loss.
    plain = create_state(jax.random.key(0), 5)
    no_demo = batch._replace(demo=None)
    assert float(loss_fn(plain.params, plain, batch, y)[0]) == pytest.approx(
        float(loss_fn(state.params, state, no_demo, y)[0]), rel=1e-6)


def test_macros_follow_the_action_set():
    paper = dict(enumerate(ACTION_SETS["paper"]))
    got = search.macros_for("paper")
    # The paper's set has no right+B: no run macro; the others map to its indices.
    assert [(paper[a], hold) for a, hold in got] == [
        (("NOOP",), 3), (("right",), 2), (("right", "A", "B"), 2), (("right", "A", "B"), 5), (("right", "A", "B"), 9),
        (("right", "A"), 6)]
    assert len(search.macros_for("complex")) == len(search.MACROS)  # complex has every one, left and down too
    simple = dict(enumerate(ACTION_SETS["simple"]))
    assert [simple[a] for a, _ in search.macros_for("simple")][-2:] == [("right", "A"), ("left",)]  # no down
    assert len(search.macros_for("right_only")) == len(search.MACROS) - 2  # neither left nor down


def test_a_short_search_is_deterministic_on_any_number_of_threads_and_replays_exactly():
    envs = [make_env(actions="paper") for _ in range(3)]
    try:
        # A narrow beam (8 of the search's 24) keeps it short; 3 threads still split it.
        # Two searches from the level start, one thread and three (the beam split 3 ways): equal paths
        # are a repeat's determinism and the thread count's irrelevance at once.
        path, flag, depth, furthest, stop, _ = search.search(envs[0], search.macros_for("paper"), max_depth=4, beam=8)
        threaded = search.search(envs, search.macros_for("paper"), max_depth=4, beam=8).actions
        xs, rewards, _ = cache.replay(envs[0], path)
    finally:
        for env in envs:
            env.close()
    assert path == threaded and not flag and (depth, stop) == (4, "depth") and xs[-1] == furthest
    assert 10 <= len(path) and xs[-1] > 60 + 40  # it went right from x_pos ~40
    assert sum(rewards) > 0


DATA = Path(__file__).resolve().parents[1] / "data"  # the search's 1-1 path as cached_demo keeps it (2026-12-17)


def test_the_cached_demonstration_replays_to_the_flag_through_the_flag_presets_pipeline():
    found, cached = cache.cached_demo(DATA, 1, 1, "paper", "paper", 4)
    assert cached and found.flag and len(found) == 304 and found.x_pos[-1] >= 3150
    assert (found.depth, found.stop) == (0, "")  # a cache made before the search said why it stopped
    config = Config(**apply_preset("flag", {}))  # its stall truncation (100 steps) too
    env = make_environment(config)
    try:
        xs, rewards, flag = cache.replay(env, found.actions)
        store = fill_store(env, found.actions, 0, config.n_step, config.gamma)
        # The search's last macro reached the flag before its end: the path stops there.
        env.reset()
        for a in found.actions[:-3]:
            env.step(a)
        info, after, played = search._play(env, env.snapshot(), (found.actions[-1], 9))
    finally:
        env.close()
    assert flag and xs == found.x_pos and rewards == pytest.approx(found.rewards)
    assert len(store) == 304 and store.done[-1] == 1 and store.reward.max() > 0
    assert info["flag_get"] and after is None and played <= 3
