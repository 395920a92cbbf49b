"""The backward curriculum (jax_mario.starts.backward): its moves on hand-made outcomes, its draws, its state."""

import json

import numpy as np
import pytest

from jax_mario.starts.backward import BackwardRestarts, moved_back

DEMO = [1, 3, 4, 1, 0] * 10  # 50 agent actions


class Restores:
    """Stands in for the actors' restore: records what the curriculum asks for."""

    def __init__(self):
        self.calls = []

    def restore(self, i, key, path):
        self.calls.append((i, key, list(path)))
        return f"obs of {key}", {"x_pos": len(path)}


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
    assert c.start(actors, 0) == ("obs of ('demo', 40)", {"x_pos": 40})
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


@pytest.mark.parametrize("kwargs", [{"prob": 1.5}, {"rate": 0.0}, {"stride": 0}, {"window": 0}, {"first": 0},
                                    {"spread": -0.1}, {"spread": 1.1}])
def test_bad_settings_are_refused(kwargs):
    settings = {"prob": 0.5, **kwargs}
    with pytest.raises(ValueError, match="invalid backward curriculum"):
        BackwardRestarts(DEMO, 1, seed=0, **settings)
    with pytest.raises(ValueError, match="at least one action"):
        BackwardRestarts([], 1, 0.5, 0)
