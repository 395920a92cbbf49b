"""--init-params: a run that starts from a trained agent's params (jax_mario.training.warm_start).

The starting params are made by hand so that the test does not hang on learning: the seed's own
draw takes the corridor's bait (return 0.1), and the same network with its output bias pushed
towards "right" walks to the goal (return 1). A run from that file, with no update, must act as it
does and end with its params, target params included, and Adam's moments still zero.
"""

import hashlib
import json

import jax
import numpy as np
import pytest
from runs import corridor, rows, untimed

from jax_mario.cli.train import train_main
from jax_mario.config import Config
from jax_mario.envs.corridor import ACTIONS, BAIT, OPTIMAL_RETURN
from jax_mario.learner.ensemble import stack
from jax_mario.learner.networks import FEATURES, init_params
from jax_mario.learner.updates import create_state
from jax_mario.playback.episodes import evaluate
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.storage.checkpoint import load_checkpoint, load_params, save_params
from jax_mario.training.agent import initial_params
from jax_mario.training.build import make_environment
from jax_mario.training.warm_start import warm_started

SEED = 5  # the small network's draw at seed 5 takes the bait (tests/training/test_learning.py)
NO_UPDATES = ["--learning-starts", "100000", "--epsilon-start", "0", "--epsilon-end", "0"]


def greedy_return(params) -> float:
    return evaluate(make_environment(Config(env="corridor")), params, episodes=1, epsilon=0.0)["mean_reward"]


@pytest.fixture(scope="module")
def walker(tmp_path_factory):
    """A params file whose greedy policy walks right: the seed's draw with a large bias on "right"."""
    params = initial_params(Config(env="corridor", network="small", seed=SEED), num_actions=2)
    assert greedy_return(params) == BAIT  # the draw itself does not walk, so only the file can
    bias = params["params"]["Dense_1"]["bias"]
    params = jax.tree.map(lambda x: x, params)
    params["params"]["Dense_1"]["bias"] = bias.at[ACTIONS.index("right")].add(100.0)
    assert greedy_return(params) == OPTIMAL_RETURN
    path = tmp_path_factory.mktemp("init") / "walker.msgpack"
    save_params(path, params)
    return path


def test_warm_started_replaces_the_online_target_and_average_params():
    learner = create_state(jax.random.key(0), 2, features=FEATURES["small"], average_updates=10)
    other = init_params(jax.random.key(1), 2, features=FEATURES["small"])
    started = warm_started(learner, other)
    for tree in (started.params, started.target_params, started.average_params):
        assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(tree), jax.tree.leaves(other)))
    assert int(started.step) == 0
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(started.opt_state),
                                                      jax.tree.leaves(learner.opt_state)))
    assert warm_started(create_state(jax.random.key(0), 2, features=FEATURES["small"]), other).average_params is None


def test_a_run_from_a_file_acts_on_it_and_keeps_it_until_it_learns(walker, tmp_path):
    run, fresh = tmp_path / "init", tmp_path / "fresh"
    flags = [*corridor(SEED), *NO_UPDATES, "--total-steps", "60", "--checkpoint-every", "1000"]
    assert train_main([*flags, "--init-params", str(walker), "--run-dir", str(run)]) == 0
    assert train_main([*flags, "--run-dir", str(fresh)]) == 0
    # Greedy on the file's params every episode reaches the goal; the seed's own draw takes the bait.
    assert {float(r["reward"]) for r in rows(run)} == {OPTIMAL_RETURN}
    assert {float(r["reward"]) for r in rows(fresh)} == {BAIT}
    assert (run / "params.msgpack").read_bytes() == walker.read_bytes()
    record = json.loads((run / "config.json").read_text())
    assert record["config"]["init_params"] == str(walker)
    assert record["init_params_sha256"] == hashlib.sha256(walker.read_bytes()).hexdigest()
    assert "init_params_sha256" not in json.loads((fresh / "config.json").read_text())
    template = create_state(jax.random.key(0), 2, features=FEATURES["small"])
    learner = load_checkpoint(run, template, ReplayBuffer(300, (4, 84, 84), 0))["learner"]
    want = jax.tree.leaves(load_params(walker))
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(learner.target_params), want))
    assert all(not np.any(x) for x in jax.tree.leaves(learner.opt_state) if np.ndim(x) > 0)  # Adam's moments: zero


def test_resume_equals_one_go_and_needs_the_file_no_more(walker, tmp_path):
    """With updates (from agent step 32): a resume from the checkpoint equals the run in one go, with
    the file gone by then, since the checkpoint holds the params."""
    flags = [*corridor(SEED), "--init-params", str(walker), "--checkpoint-every", "1000"]
    assert train_main([*flags, "--total-steps", "300", "--run-dir", str(tmp_path / "one")]) == 0
    assert train_main([*flags, "--total-steps", "150", "--run-dir", str(tmp_path / "split")]) == 0
    moved = walker.with_name("moved.msgpack")
    walker.rename(moved)
    try:
        assert train_main(["--resume", str(tmp_path / "split"), "--total-steps", "300", "--no-progress"]) == 0
    finally:
        moved.rename(walker)
    one, split = rows(tmp_path / "one"), rows(tmp_path / "split")
    assert len(one) >= 2 and untimed(one) == untimed(split)
    assert (tmp_path / "one" / "params.msgpack").read_bytes() == (tmp_path / "split" / "params.msgpack").read_bytes()
    assert (tmp_path / "one" / "params.msgpack").read_bytes() != walker.read_bytes()  # it learned from there


def test_a_missing_file_exits_2_and_writes_nothing(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_main([*corridor(SEED), "--init-params", str(tmp_path / "none.msgpack"), "--run-dir", str(tmp_path / "x")])
    assert e.value.code == 2
    assert "invalid --init-params" in capsys.readouterr().err and not (tmp_path / "x").exists()


@pytest.mark.parametrize("kind, flags, message", [
    ("dueling", [], "dueling"),
    ("nature", [], "'nature' network, but the run trains --network small"),
    ("ensemble", [], "snapshot ensemble"),
    ("walker", ["--dueling"], "dueling"),
])
def test_a_file_of_another_network_is_refused_in_one_line(walker, tmp_path, capsys, kind, flags, message):
    path = tmp_path / f"{kind}.msgpack"
    key = jax.random.key(0)
    if kind == "walker":
        path = walker
    elif kind == "ensemble":
        save_params(path, stack([load_params(walker), load_params(walker)]))
    else:
        save_params(path, init_params(key, 2, dueling=kind == "dueling", features=FEATURES[
            "nature" if kind == "nature" else "small"]))
    capsys.readouterr()
    run = tmp_path / "x"
    assert train_main([*corridor(SEED), *flags, "--init-params", str(path), "--run-dir", str(run)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and message in err[-1]
    assert not run.exists()
