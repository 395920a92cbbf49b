"""Sticky actions in training (jax_mario.envs.sticky): Machado et al. 2018's repetition at the agent step."""

import numpy as np

from jax_mario.envs.sticky import STREAM, repeats, sticky


def test_p_zero_executes_the_chosen_actions_and_draws_nothing():
    chosen = np.array([3, 1, 4])
    assert sticky(chosen, [0, 2, 2], 0.0, seed=7, step=11) is chosen


def test_p_one_repeats_the_previous_action_except_at_an_episodes_first_step():
    executed = sticky(np.array([3, 1, 4]), [0, None, 2], 1.0, seed=7, step=11)
    np.testing.assert_array_equal(executed, [0, 1, 2])
    assert executed.dtype == np.array([3]).dtype


def test_the_draws_are_the_seed_and_steps_own_generator():
    # by hand: numpy's generator keyed by (seed, STREAM, step), one uniform per environment
    u = np.random.default_rng([5, STREAM, 40]).random(4)
    np.testing.assert_array_equal(repeats(5, 40, 4, 0.5), u < 0.5)
    chosen, previous = np.array([1, 1, 1, 1]), [0, 2, 3, 4]
    expected = [prev if r else 1 for prev, r in zip(previous, u < 0.5)]
    np.testing.assert_array_equal(sticky(chosen, previous, 0.5, seed=5, step=40), expected)
    # the same (seed, step) draws the same, whenever it is asked: a resumed run repeats as an unbroken one
    np.testing.assert_array_equal(sticky(chosen, previous, 0.5, 5, 40), sticky(chosen, previous, 0.5, 5, 40))


def test_the_repeat_rate_is_p():
    n, p = 20_000, 0.25
    rate = np.mean([repeats(0, step, 1, p)[0] for step in range(n)])
    assert abs(rate - p) < 4 * np.sqrt(p * (1 - p) / n)


# -- in training, on the real emulator ------------------------------------------------------------

def test_training_steps_the_repeated_action_and_replays_the_chosen_one(tmp_path):
    import jax
    from runs import train

    from jax_mario.learner.networks import FEATURES
    from jax_mario.learner.updates import create_state
    from jax_mario.replay.buffer import ReplayBuffer
    from jax_mario.storage.checkpoint import load_checkpoint

    d = tmp_path / "sticky"
    # epsilon 1 throughout: uniform choices, so about half the steps repeat a different action
    assert train(d, "--train-sticky", "0.5", "--total-steps", "120", "--epsilon-start", "1", "--epsilon-end", "1",
                 "--replay", "stacks", "--checkpoint-every", "1000", "--stall-steps", "1000") == 0
    replay = ReplayBuffer(300, (4, 84, 84), 0)
    loaded = load_checkpoint(d, create_state(jax.random.key(0), 5, variant="ddqn", target_every=50,
                                               features=FEATURES["small"]), replay)
    executed = loaded["progress"]["envs"][0]["actions"]  # the episode under way: what the emulator played
    k = len(executed)
    assert 20 <= k <= 120, "the checkpoint should fall inside an episode of some length"
    chosen = replay.action[120 - k:120]  # 1-step returns, one environment: the replay's t-th row is step t's
    expected = []
    for j, t in enumerate(range(120 - k, 120)):
        repeat = j > 0 and repeats(1, t, 1, 0.5)[0]  # --seed 1 (tests/runs.py SMALL)
        expected.append(expected[-1] if repeat else int(chosen[j]))
    assert executed == expected
    assert sum(int(a) != b for a, b in zip(chosen, executed)) >= 5  # it did repeat, and the replay kept the choice


def test_a_run_with_sticky_training_resumes_as_one_that_never_stopped(tmp_path):
    from runs import resumed_equals_one_go

    # The trainer repeats the actions, whatever the game: the corridor, without an emulator.
    resumed_equals_one_go(tmp_path, ["--env", "corridor", "--train-sticky", "0.25", "--num-envs", "2",
                                     "--checkpoint-every", "1000"], total=240)


def test_bad_train_sticky_exits_2(tmp_path):
    import pytest

    from jax_mario.cli.train import train_main

    for bad in ("1", "-0.1", "often"):
        with pytest.raises(SystemExit) as e:
            train_main(["--train-sticky", bad, "--run-dir", str(tmp_path / "x"), "--no-progress"])
        assert e.value.code == 2
    assert not (tmp_path / "x").exists()
