"""A demonstration's store beside the agent's replay (jax_mario.replay.demonstration)."""

import numpy as np
import pytest

from jax_mario.envs.corridor import Corridor
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.replay.demonstration import DemoReplay, demo_count, fill_store
from jax_mario.replay.prioritized import PrioritizedReplay

RIGHT = [1, 1, 1, 1]  # the corridor's demonstration: four steps right reach the goal


def agent_buffer(capacity=50, seed=0):
    return ReplayBuffer(capacity, (4, 84, 84), seed, n_step=3, gamma=0.9)


def feed(buffer, steps, seed=1):
    """``steps`` agent steps of random play on the corridor into ``buffer``."""
    env, rng = Corridor(), np.random.default_rng(seed)
    obs, _ = env.reset()
    buffer.begin_episode(obs)
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(int(rng.integers(2)))
        buffer.record(0, r, obs, term, trunc)
        if term or trunc:
            obs, _ = env.reset()
            buffer.begin_episode(obs)


def test_the_store_holds_the_demonstrations_n_step_transitions():
    store = fill_store(Corridor(), RIGHT, seed=0, n_step=3, gamma=0.9)
    assert len(store) == store.capacity == 4
    # From cell 1: three steps with no reward then the goal's 1.0; 3-step returns and their horizons.
    np.testing.assert_allclose(store.reward, [0.0, 0.9**2, 0.9, 1.0])
    np.testing.assert_array_equal(store.horizon, [3, 3, 2, 1])
    np.testing.assert_array_equal(store.done, [0, 1, 1, 1])
    np.testing.assert_array_equal(store.action, RIGHT)


def test_a_demonstration_that_misses_the_flag_is_refused():
    with pytest.raises(ValueError, match="do not reach the flag"):
        fill_store(Corridor(), [1, 1, 1], 0, 1, 0.9)
    with pytest.raises(ValueError, match="ended at its step 1 of 3"):
        fill_store(Corridor(), [0, 1, 1], 0, 1, 0.9)  # one step left: the bait ends it


@pytest.mark.parametrize("batch, share, k", [(32, 0.25, 8), (32, 0.0, 0), (32, 0.1, 3), (10, 0.05, 0)])
def test_demo_count(batch, share, k):
    assert demo_count(batch, share) == k


def test_every_batch_holds_its_share_and_the_store_survives_any_number_of_wraps():
    store = fill_store(Corridor(), RIGHT, 0, 3, 0.9)
    before = {name: getattr(store, name).copy() for name in ("obs", "next_obs", "action", "reward", "done")}
    replay = DemoReplay(agent_buffer(capacity=50), store, share=0.25)
    for wraps in range(1, 6):
        feed(replay, 60, seed=wraps)  # more than the agent's capacity each time
        batch = replay.sample(32)
        assert batch.obs.shape == (32, 4, 84, 84) and batch.weight is None
        np.testing.assert_array_equal(batch.demo, [0] * 24 + [1] * 8)
        # The demonstration's part is the store's, whose arrays nothing wrote since.
        for o in batch.obs[24:]:
            assert any(np.array_equal(o, s) for s in before["obs"])
        assert all(np.array_equal(getattr(store, n), v) for n, v in before.items())
        replay.update_priorities(np.zeros(32))
    assert replay.agent.added == 300 and len(replay) == 50


def test_prioritized_agent_part_gets_its_own_td_errors_and_the_demo_weight_one():
    store = fill_store(Corridor(), RIGHT, 0, 3, 0.9)
    prioritized = PrioritizedReplay(agent_buffer(), 0.6, 0.4, 1000)
    replay = DemoReplay(prioritized, store, share=0.25)
    feed(replay, 40)
    batch = replay.sample(8)
    assert batch.weight.shape == (8,) and np.all(batch.weight[6:] == 1) and np.all(batch.weight[:6] <= 1)
    replay.update_priorities(np.arange(8, dtype=float))
    ((drawn, td),) = prioritized._pending
    assert len(drawn) == 1 and list(td) == [0, 1, 2, 3, 4, 5]  # the agent's six only
    # K batches at once (updates_per_call): each batch's agent part.
    replay.sample(8), replay.sample(8)
    replay.update_priorities(np.arange(16, dtype=float).reshape(2, 8))
    assert np.asarray(prioritized._pending[-1][1]).tolist() == [[0, 1, 2, 3, 4, 5], [8, 9, 10, 11, 12, 13]]


def test_the_store_alone_and_the_state_round_trip():
    store = fill_store(Corridor(), RIGHT, 0, 3, 0.9)
    replay = DemoReplay(agent_buffer(), store, share=0.25)
    pre = replay.sample_store(6)
    assert np.all(pre.demo == 1) and pre.action.tolist() == [1] * 6
    feed(replay, 30)
    arrays, meta = replay.state()
    twin = DemoReplay(agent_buffer(), fill_store(Corridor(), RIGHT, 0, 3, 0.9), share=0.25)
    twin.load_state(arrays, meta)
    a, b = replay.sample(16), twin.sample(16)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    with pytest.raises(ValueError, match="without a demonstration"):
        twin.load_state(*agent_buffer().state())
