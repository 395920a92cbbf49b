"""The backward curriculum (jax_mario.starts.backward): its moves on hand-made outcomes, its draws, its state."""

import json

import numpy as np
import pytest

from jax_mario.starts.backward import BackwardRestarts, moved_back

DEMO = [1, 3, 4, 1, 0] * 10  # 50 agent actions


class Restores:
    """Stands in for the actors' restore: records what the curriculum asks for."""

    def __init__(self, dies=False):
        self.calls, self.after, self.dies = [], [], dies

    def restore(self, i, key, path, after=()):
        self.calls.append((i, key, list(path)))
        self.after.append(list(after))
        return f"obs of {key}", {"x_pos": len(path), "after": 0 if self.dies else len(after)}


def end(curriculum, actors, i, flag):
    curriculum.after_step(actors, i, [], 0, True, flag)


def test_moved_back_by_hand():
    assert moved_back(40, [1, 0], 3, 0.5, 10) == 40  # fewer than the window
    assert moved_back(40, [1, 0, 0], 3, 0.5, 10) == 40  # 1/3 < 0.5
    assert moved_back(40, [0, 1, 1], 3, 0.5, 10) == 30
    assert moved_back(40, [1, 1, 1, 0, 0, 1], 3, 0.5, 10) == 40  # the last 3 only: 1/3
    assert moved_back(5, [1, 1, 1], 3, 0.5, 10) == 0  # not below the level start


def test_the_start_moves_back_on_a_hand_made_sequence_of_outcomes():
    actors = Restores()
    c = BackwardRestarts(DEMO, num_envs=2, prob=1.0, seed=0, first=10, stride=15, rate=2 / 3, window=3)
    assert c.tau == 40
    assert c.start(actors, 0) == ("obs of ('demo', 40)", {"x_pos": 40, "after": 0})
    assert actors.calls == [(0, ("demo", 40), DEMO[:40])] and c.path(0) == DEMO[:40]
    c.start(actors, 1)  # environment 1 also starts from 40, and is still playing when the start moves
    for flag in (1, 0):
        end(c, actors, 0, flag)
        c.start(actors, 0)
    assert c.tau == 40 and c.outcomes == [1, 0]
    end(c, actors, 0, 1)  # [1, 0, 1]: 2/3 of the last 3
    assert (c.tau, c.outcomes, c.moves) == (25, [], [25])
    end(c, actors, 1, 1)  # began at 40: it does not count for 25
    assert c.outcomes == []
    for _ in range(3):
        c.start(actors, 0)
        assert c.path(0) == DEMO[:25]
        end(c, actors, 0, 1)
    assert c.tau == 10 and c.moves == [25, 10]
    for _ in range(3):
        c.start(actors, 0)
        end(c, actors, 0, 1)
    assert c.tau == 0 and c.moves == [25, 10, 0]
    # At tau 0 every episode starts at the level start, and counts for nothing here.
    assert c.start(actors, 0) is None and c.path(0) == []
    end(c, actors, 0, 1)
    assert c.moves == [25, 10, 0]


def test_a_share_of_episodes_starts_at_the_level_start_and_the_draws_are_the_seeds():
    def starts(seed):
        c = BackwardRestarts(DEMO, 1, prob=0.5, seed=seed)
        return [c.start(Restores(), 0) is not None for _ in range(400)]

    assert starts(3) == starts(3) != starts(4)
    assert 0.4 < sum(starts(3)) / 400 < 0.6
    never = BackwardRestarts(DEMO, 1, prob=0.0, seed=0)
    assert all(never.start(Restores(), 0) is None for _ in range(20))


def test_its_state_round_trips_through_json_and_continues_the_same():
    def play(c, actors, n):
        out = []
        for k in range(n):
            c.start(actors, k % 2)
            end(c, actors, k % 2, k % 3 != 0)
            out.append((c.tau, c.path(0)[-1:] if c.path(0) else None))
        return out

    a = BackwardRestarts(DEMO, 2, prob=0.7, seed=1, stride=5, window=4, rate=0.5, spread=0.3)
    play(a, Restores(), 30)
    b = BackwardRestarts(DEMO, 2, prob=0.7, seed=1, stride=5, window=4, rate=0.5, spread=0.3)
    b.load_state(json.loads(json.dumps(a.state())))
    assert play(a, Restores(), 40) == play(b, Restores(), 40)
    with pytest.raises(ValueError, match="demonstration has 50 actions"):
        BackwardRestarts(DEMO[:20], 2, 0.7, 1).load_state(a.state())


def test_a_spread_draws_starts_from_tau_to_the_end_and_only_starts_at_tau_count():
    actors = Restores()
    c = BackwardRestarts(DEMO, 1, prob=1.0, seed=2, first=20, stride=10, rate=1.0, window=2, spread=1.0)
    assert c.tau == 30
    taus = []
    for _ in range(400):
        c.start(actors, 0)
        taus.append(c.starts[0].tau)
        assert actors.calls[-1] == (0, ("demo", taus[-1]), DEMO[:taus[-1]]) and c.path(0) == DEMO[:taus[-1]]
        if taus[-1] != 30:  # a win from anywhere but tau leaves tau's count alone
            end(c, actors, 0, 1)
            assert c.outcomes == []
    assert set(taus) == set(range(30, 50))  # [tau, end): 20 points, each about 20 times
    assert 0.03 < taus.count(30) / 400 < 0.08
    # Half the starts spread: tau about 0.5 + 0.5 / 20 of the time, and the seed fixes the draws.
    def draws(seed):
        h = BackwardRestarts(DEMO, 1, prob=1.0, seed=seed, first=20, spread=0.5)
        return [(h.start(Restores(), 0), h.starts[0].tau)[1] for _ in range(400)]

    assert draws(5) == draws(5) != draws(6)
    assert 0.45 < draws(5).count(30) / 400 < 0.62 and max(draws(5)) == 49
    # No spread: not one extra draw, so runs without one keep their starts.
    plain = BackwardRestarts(DEMO, 1, prob=0.5, seed=7)
    reference = np.random.default_rng([7, 0xBAC])
    for _ in range(50):
        assert (plain.start(Restores(), 0) is not None) == (reference.random() < 0.5)
    assert plain.rng.bit_generator.state == reference.bit_generator.state


def test_noise_perturbs_each_start_from_the_demonstration_and_the_path_replays_it():
    """Up to K = 3 uniformly random actions after the state at tau; the path a resume replays holds them."""
    actors = Restores()
    c = BackwardRestarts(DEMO, 1, prob=1.0, seed=4, first=20, noise=3, num_actions=5)
    lengths = []
    for _ in range(400):
        c.start(actors, 0)
        after = actors.after[-1]
        assert actors.calls[-1] == (0, ("demo", 30), DEMO[:30])  # the cached state at tau, then the noise
        assert c.starts[0].noise == after and c.path(0) == DEMO[:30] + after
        assert all(0 <= a < 5 for a in after)
        lengths.append(len(after))
    assert set(lengths) == {0, 1, 2, 3} and all(60 < lengths.count(k) < 140 for k in range(4))
    # A perturbation that ends the episode is not kept: the start is the state at tau itself.
    dying = Restores(dies=True)
    c.start(dying, 0)
    assert c.starts[0].noise == [] and c.path(0) == DEMO[:30]
    # It round-trips through the checkpoint's JSON.
    c.start(actors, 0)
    copy = BackwardRestarts(DEMO, 1, prob=1.0, seed=0, first=20, noise=3, num_actions=5)
    copy.load_state(json.loads(json.dumps(c.state())))
    assert copy.path(0) == c.path(0) and [copy.start(Restores(), 0) for _ in range(5)] != None
    # Without noise: not one extra draw (the runs before the lever keep their starts).
    plain, noisy = BackwardRestarts(DEMO, 1, prob=1.0, seed=9), BackwardRestarts(DEMO, 1, prob=1.0, seed=9, noise=2)
    plain.start(Restores(), 0), noisy.start(Restores(), 0)
    assert plain.rng.bit_generator.state != noisy.rng.bit_generator.state


def test_a_perturbed_restore_on_the_emulator_is_the_replay_of_its_path():
    """The actors' restore with actions after it lands where replaying the whole path from the level start does."""
    from jax_mario.envs.actors import ThreadActors
    from jax_mario.envs.mario import make_env

    actors = ThreadActors(make_env, 1)
    try:
        prefix, after = DEMO[:12], [1, 1, 0, 4]
        obs, info = actors.restore(0, ("demo", 12), prefix, after)
        assert info["after"] == 4
        np.testing.assert_array_equal(obs, actors.replay(0, None, prefix + after))
        again, _ = actors.restore(0, ("demo", 12), prefix, after)  # from the cached state this time
        np.testing.assert_array_equal(again, obs)
    finally:
        actors.close()


@pytest.mark.parametrize("kwargs", [{"prob": 1.5}, {"rate": 0.0}, {"stride": 0}, {"window": 0}, {"first": 0},
                                    {"spread": -0.1}, {"spread": 1.1}])
def test_bad_settings_are_refused(kwargs):
    settings = {"prob": 0.5, **kwargs}
    with pytest.raises(ValueError, match="invalid backward curriculum"):
        BackwardRestarts(DEMO, 1, seed=0, **settings)
    with pytest.raises(ValueError, match="at least one action"):
        BackwardRestarts([], 1, 0.5, 0)


def test_a_run_with_perturbed_starts_resumes_exactly(tmp_path):
    """The corridor's shortest path as the demonstration, every other episode from a perturbed state of it."""
    from runs import resumed_equals_one_go

    rows = resumed_equals_one_go(tmp_path, ["--env", "corridor", "--demo", "search", "--restarts", "backward",
                                            "--backward-first", "3", "--backward-noise", "3", "--learning-starts",
                                            "32"], total=300)
    starts = {int(r["start_x_pos"]) for r in rows if r["restarted"] == "1"}
    assert len(starts) > 1, "perturbed starts from the demonstration's state should begin at several positions"


def test_a_negative_noise_is_refused_in_one_line(tmp_path, capsys):
    from jax_mario.cli.train import train_main

    with pytest.raises(SystemExit) as e:
        train_main(["--env", "corridor", "--backward-noise", "-1", "--run-dir", str(tmp_path / "x")])
    assert e.value.code == 2 and "invalid --backward-noise: must be >= 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
