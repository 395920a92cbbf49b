"""Sticky actions in training (jax_mario.envs.sticky): Machado et al. 2018's repetition at the agent
step, and at the emulator frame (--train-sticky-at frame), against the evaluations' per-frame draws."""

import numpy as np

from jax_mario.envs.sticky import (
    FRAME_STREAM,
    STREAM,
    delays,
    executed,
    pack,
    repeats,
    sticky,
    unpack,
)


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


def test_a_delay_is_the_count_of_leading_repeats_by_hand():
    u = np.random.default_rng([5, FRAME_STREAM, 40]).random((3, 4))
    by_hand = [next((f for f in range(4) if u[i, f] >= 0.5), 4) for i in range(3)]
    np.testing.assert_array_equal(delays(5, 40, 3, 0.5, 4), by_hand)
    np.testing.assert_array_equal(delays(5, 40, 3, 1.0, 4), [4, 4, 4])  # every frame repeats: the whole step
    np.testing.assert_array_equal(delays(5, 40, 3, 0.0, 4), [0, 0, 0])


def test_delays_follow_machados_per_frame_law():
    """P(k) = p^k (1 - p) for k < 4, p^4 for the whole step (p = 0.25: 0.75, 0.1875, 0.047, 0.012, 0.004)."""
    p, n = 0.25, 40_000
    k = np.concatenate([delays(0, step, 8, p, 4) for step in range(n // 8)])
    law = np.array([p ** j * (1 - p) for j in range(4)] + [p ** 4])
    observed = np.bincount(k, minlength=5) / n
    assert np.all(np.abs(observed - law) < 4 * np.sqrt(law * (1 - law) / n) + 1e-4)


def test_a_packed_step_unpacks_to_its_action_and_delay():
    assert [unpack(int(pack(a, d, 5)), 5) for a, d in [(0, 0), (4, 0), (3, 2), (1, 4)]] == [(0, 0), (4, 0), (3, 2),
                                                                                           (1, 4)]
    assert pack(3, 0, 5) == 3  # a step without delay is the plain action: demonstrations' paths stay as they were
    np.testing.assert_array_equal(executed(np.array([3, 1]), [None, None], 1.0, "frame", 0, 0, 5, 4), [23, 21])
    chosen = np.array([3, 1])
    assert executed(chosen, [0, 0], 0.0, "frame", 0, 0, 5, 4) is chosen


# -- on the real emulator ---------------------------------------------------------------------------

def _play(env, steps):
    """Observations and x_pos of ``steps`` (an action, or (action, delay)) until the episode ends."""
    out = []
    for s in steps:
        obs, _, terminated, truncated, info = env.step(*s) if isinstance(s, tuple) else env.step(s)
        out.append((obs, info["x_pos"], info["y_pos"]))
        if terminated or truncated:
            break
    return out


def test_a_delayed_step_is_the_evaluations_per_frame_sticky_action():
    """The oracle: MarioEnv(sticky=p), whose every frame draws its own repeat (the evaluations'), plays
    what the same actions with delays of the same draws' leading repeats play."""
    from jax_mario.envs.mario import make_env

    actions = np.random.default_rng(3).choice([1, 2, 3, 4, 0], 60, p=[0.3, 0.2, 0.3, 0.1, 0.1])
    stuck = make_env(sticky=0.5)
    stuck.reset(seed=11)
    reference = _play(stuck, [int(a) for a in actions])
    draws = np.random.default_rng(11).random((60, 4)) < 0.5  # MarioEnv's own stream: one draw a frame
    ks = np.where(draws.all(1), 4, draws.argmin(1))
    plain = make_env()
    plain.reset(seed=11)
    delayed = _play(plain, [(int(a), int(k)) for a, k in zip(actions, ks)])
    assert len(delayed) == len(reference) >= 30 and sum(ks > 0) >= 20
    for (o1, x1, y1), (o2, x2, y2) in zip(reference, delayed):
        assert (x1, y1) == (x2, y2)
        np.testing.assert_array_equal(o1, o2)
    undelayed = make_env()
    undelayed.reset(seed=11)
    assert [x for _, x, _ in _play(undelayed, [int(a) for a in actions])] != [x for _, x, _ in reference]


def test_a_snapshot_keeps_the_buttons_a_delay_repeats():
    """A restored state delays into the buttons its own last frame held, not the restoring env's."""
    from jax_mario.envs.mario import make_env

    a, b = make_env(), make_env()
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(12):
        a.step(3)  # jump right: its last frame holds right+A
    saved = a.snapshot()
    after = _play(a, [(0, 4), (0, 2)])
    b.step(0)  # b's own last frame: nothing pressed
    b.restore(saved)
    again = _play(b, [(0, 4), (0, 2)])
    for (o1, x1, _), (o2, x2, _) in zip(after, again):
        assert x1 == x2
        np.testing.assert_array_equal(o1, o2)


def test_a_delay_outside_the_step_is_one_line():
    import pytest

    from jax_mario.envs.mario import make_env

    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"invalid delay 5: valid delays are 0\.\.4 frames"):
        env.step(1, 5)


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


# Frame-sticky training's resume, with frontier restarts and its drawn delays checked, is a lever of
# tests/starts/test_restarts.py::test_mario_resume_with_every_lever_equals_one_go.


def test_the_corridor_refuses_frame_sticky_training(tmp_path, capsys):
    import pytest

    from jax_mario.cli.train import train_main

    with pytest.raises(SystemExit) as e:
        train_main(["--env", "corridor", "--train-sticky", "0.25", "--train-sticky-at", "frame",
                    "--run-dir", str(tmp_path / "x"), "--no-progress"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "--train-sticky-at" in err and "step" in err
    with pytest.raises(SystemExit) as e:
        train_main(["--train-sticky-at", "frames", "--run-dir", str(tmp_path / "x"), "--no-progress"])
    assert e.value.code == 2 and "'step', 'frame'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_bad_train_sticky_exits_2(tmp_path):
    import pytest

    from jax_mario.cli.train import train_main

    for bad in ("1", "-0.1", "often"):
        with pytest.raises(SystemExit) as e:
            train_main(["--train-sticky", bad, "--run-dir", str(tmp_path / "x"), "--no-progress"])
        assert e.value.code == 2
    assert not (tmp_path / "x").exists()
