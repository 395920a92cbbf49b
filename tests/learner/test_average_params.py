"""--average-updates: the online params' moving average, kept beside them (Polyak averaging; Nikishin
et al. 2018 for deep RL). By hand, in the jitted update, through the checkpoint format (unchanged
without it), and through bin/train.py: the files it writes, exact resume, refused values.
"""

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization
from runs import rows, train
from td_cases import random_batch

from jax_mario.learner.networks import FEATURES
from jax_mario.learner.updates import average_decay, create_state, moving_average, update
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.storage import rundir
from jax_mario.storage.checkpoint import load_checkpoint, load_params
from jax_mario.storage.rundir import read_config
from jax_mario.training.agent import make_learner


def test_the_average_by_hand():
    """decay 0.75: 0.75 [1, 2] + 0.25 [3, 6] = [1.5, 3]; H = 4 updates gives that decay, 0 none."""
    got = moving_average({"w": jnp.array([1.0, 2.0])}, {"w": jnp.array([3.0, 6.0])}, 0.75)
    np.testing.assert_allclose(got["w"], [1.5, 3.0])
    assert (average_decay(4), average_decay(1), average_decay(0)) == (0.75, 0.0, 0.0)


def test_every_update_moves_the_average_a_quarter_of_the_way_with_h_4():
    """a_0 = theta_0 and a_k = 0.75 a_(k-1) + 0.25 theta_k after the k-th update, from the online
    params each update produced, which it does not equal."""
    state = create_state(jax.random.key(0), 5, features=FEATURES["small"], average_updates=4)
    want = state.params
    for k in range(3):
        state, _ = update(state, random_batch(k))
        want = jax.tree.map(lambda a, p: 0.75 * a + 0.25 * p, want, state.params)
    for got, expected in zip(jax.tree.leaves(state.average_params), jax.tree.leaves(want), strict=True):
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-7)
    assert not all(np.allclose(a, b) for a, b in zip(jax.tree.leaves(state.average_params),
                                                       jax.tree.leaves(state.params), strict=True))


def test_without_it_the_learner_and_its_checkpoint_bytes_are_as_before():
    """Off, nothing is kept and the serialised state holds the four fields it always held, so
    checkpoints written before the lever load; on, the online params' updates are the same."""
    on = create_state(jax.random.key(0), 5, features=FEATURES["small"], average_updates=10)
    off = create_state(jax.random.key(0), 5, features=FEATURES["small"])
    assert off.average_params is None
    assert sorted(serialization.to_state_dict(off)) == ["opt_state", "params", "step", "target_params"]
    assert sorted(serialization.to_state_dict(on)) == ["average_params", "opt_state", "params", "step",
                                                      "target_params"]
    stepped_on, _ = update(on, random_batch(0))
    stepped_off, _ = update(off, random_batch(0))
    for a, b in zip(jax.tree.leaves(stepped_on.params), jax.tree.leaves(stepped_off.params), strict=True):
        assert np.array_equal(a, b)  # the average watches the update, it does not change it
    restored = serialization.from_bytes(on, serialization.to_bytes(stepped_on))
    for a, b in zip(jax.tree.leaves(restored.average_params), jax.tree.leaves(stepped_on.average_params),
                    strict=True):
        assert np.array_equal(a, b)


CORRIDOR = ["--env", "corridor", "--average-updates", "20"]


def csv_rows(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_run_keeps_the_average_beside_its_params_and_at_every_evaluation(tmp_path):
    """A corridor run of 200 agent steps (90 updates), evaluated at 100 and 200: the evaluations play the
    online params (best.msgpack is one of theirs, as without the option), average.msgpack holds the
    checkpoint's average and params.msgpack its online params, and each evaluation's average is
    kept as snapshots/average-STEP.msgpack, the last one the final average."""
    d = tmp_path / "run"
    assert train(d, *CORRIDOR, "--total-steps", "200", "--eval-every", "100", "--eval-episodes", "1") == 0
    config = read_config(d)
    template = make_learner(config, jax.random.key(0), 2)
    learner = load_checkpoint(d, template, ReplayBuffer(config.buffer_size, (4, 84, 84), 0))["learner"]
    assert int(learner.step) > 0

    def same(path, params) -> bool:
        return all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(load_params(path)), jax.tree.leaves(params),
                                                        strict=True))

    assert same(d / "average.msgpack", learner.average_params) and same(d / "params.msgpack", learner.params)
    assert not same(d / "average.msgpack", learner.params)
    assert sorted(p.name for p in (d / "snapshots").iterdir()) == ["average-0000000100.msgpack",
                                                                   "average-0000000200.msgpack"]
    assert same(d / "snapshots" / "average-0000000200.msgpack", learner.average_params)
    assert not same(d / "snapshots" / "average-0000000100.msgpack", learner.average_params)
    best = rundir.read_best(d)["agent_steps"]
    assert same(d / "best.msgpack", learner.params) == (best == 200)


def test_a_run_with_it_trains_and_evaluates_bit_for_bit_as_one_without(tmp_path):
    from runs import untimed

    flags = ["--env", "corridor", "--total-steps", "200", "--eval-every", "100", "--eval-episodes", "2"]
    assert train(tmp_path / "on", *flags, "--average-updates", "20") == 0
    assert train(tmp_path / "off", *flags) == 0
    assert untimed(rows(tmp_path / "on")) == untimed(rows(tmp_path / "off"))
    for name in ("params.msgpack", "best.msgpack"):
        assert (tmp_path / "on" / name).read_bytes() == (tmp_path / "off" / name).read_bytes()
    evals = [[{k: v for k, v in r.items() if "seconds" not in k} for r in csv_rows(tmp_path / run / "evaluations.csv")]
             for run in ("on", "off")]
    assert evals[0] == evals[1] and len(evals[0]) == 2


def test_evaluate_plays_a_runs_average_and_a_run_without_one_says_why(tmp_path, capsys):
    from jax_mario.cli.evaluate import evaluate_main

    assert train(tmp_path / "on", *CORRIDOR, "--total-steps", "100") == 0
    assert evaluate_main([str(tmp_path / "on"), "--params", "average", "--episodes", "1"]) == 0
    assert train(tmp_path / "off", "--env", "corridor", "--total-steps", "100") == 0
    capsys.readouterr()
    assert evaluate_main([str(tmp_path / "off"), "--params", "average", "--episodes", "1"]) != 0
    assert "without --average-updates" in capsys.readouterr().err


def test_a_run_with_it_resumes_exactly(tmp_path):
    from runs import resumed_equals_one_go

    resumed_equals_one_go(tmp_path, CORRIDOR, total=240)


@pytest.mark.parametrize("bad", ["-1", "0.5"])
def test_bad_values_are_refused_in_one_line(bad, capsys):
    from runs import refused

    assert "--average-updates" in refused(["--average-updates", bad], capsys)
