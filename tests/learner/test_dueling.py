"""The dueling head (Wang et al. 2016, equation 9), opt-in: network, update, files, runs."""

import json
import shutil

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from runs import rows, untimed

from jax_mario.cli.evaluate import evaluate_main
from jax_mario.cli.train import train_main
from jax_mario.config import Config
from jax_mario.learner.networks import (
    FEATURES,
    Head,
    QNetwork,
    combine_streams,
    head_of,
    init_params,
    num_params,
    q_network,
)
from jax_mario.learner.updates import create_state, update
from jax_mario.replay.batch import Batch
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.storage.checkpoint import (
    load_checkpoint,
    load_params,
    save_checkpoint,
    save_params,
)
from jax_mario.storage.files import FileError
from jax_mario.storage.rundir import write_config

CONVS = (8 * 8 * 4 * 32 + 32) + (4 * 4 * 32 * 64 + 64) + (3 * 3 * 64 * 64 + 64)
HIDDEN = 7 * 7 * 64 * 512 + 512
PLAIN_TO_DUELING = "params are for the plain head, but the config asks for the dueling one"
DUELING_TO_PLAIN = "params are for the dueling head, but the config asks for the plain one"


class PaperQNetwork(nn.Module):
    """The Q-network exactly as it was before the dueling head: its params must not change."""

    num_actions: int

    @nn.compact
    def __call__(self, obs):
        he = nn.initializers.kaiming_normal()
        x = jnp.transpose(obs, (0, 2, 3, 1)).astype(jnp.float32) / 255.0
        x = nn.relu(nn.Conv(32, (8, 8), strides=(4, 4), padding="VALID", kernel_init=he)(x))
        x = nn.relu(nn.Conv(64, (4, 4), strides=(2, 2), padding="VALID", kernel_init=he)(x))
        x = nn.relu(nn.Conv(64, (3, 3), strides=(1, 1), padding="VALID", kernel_init=he)(x))
        x = x.reshape((x.shape[0], -1))
        x = nn.relu(nn.Dense(512, kernel_init=he)(x))
        return nn.Dense(self.num_actions, kernel_init=he)(x)


def random_obs(n=6, seed=1):
    return jax.random.randint(jax.random.key(seed), (n, 4, 84, 84), 0, 256).astype(jnp.uint8)


def perturbed(params, seed=7, scale=0.05):
    """Params with every leaf moved, biases included: a fresh init has zero biases, which hide bugs."""
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(jax.random.key(seed), len(leaves))
    return jax.tree.unflatten(tree, [x + scale * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])


def torso(p, obs):
    """The three convolutions with lax in NCHW (the PyTorch layout), flattened as Flax does (HWC)."""
    x = obs.astype(jnp.float32) / 255.0
    for name, stride in (("Conv_0", 4), ("Conv_1", 2), ("Conv_2", 1)):
        x = jax.lax.conv_general_dilated(x, p[name]["kernel"], (stride, stride), "VALID",
                                         dimension_numbers=("NCHW", "HWIO", "NCHW"))
        x = jax.nn.relu(x + p[name]["bias"][None, :, None, None])
    return jnp.transpose(x, (0, 2, 3, 1)).reshape(x.shape[0], -1)


def stream(p, hidden, out, x):
    """One stream, Dense(512)-ReLU-Dense, written out with jnp."""
    h = jax.nn.relu(x @ p[hidden]["kernel"] + p[hidden]["bias"])
    return h @ p[out]["kernel"] + p[out]["bias"]


# -- the network ---------------------------------------------------------------------------


def test_parameter_counts_of_both_heads():
    assert CONVS == 77_984
    value, advantage = HIDDEN + 512 * 1 + 1, HIDDEN + 512 * 5 + 5
    assert (value, advantage) == (1_606_657, 1_608_709)
    # Shapes alone (jax.eval_shape): the counts need no numbers computed.
    dueling = jax.eval_shape(lambda: init_params(jax.random.key(0), 5, dueling=True))
    assert num_params(dueling) == CONVS + value + advantage == 3_293_350
    plain = jax.eval_shape(lambda: init_params(jax.random.key(0), 5))
    assert num_params(plain) == CONVS + (HIDDEN + 512 * 5 + 5) == 1_686_693
    shapes = {k: v["kernel"].shape for k, v in dueling["params"].items()}
    assert shapes == {"Conv_0": (8, 8, 4, 32), "Conv_1": (4, 4, 32, 64), "Conv_2": (3, 3, 64, 64),
                      "value_hidden": (3136, 512), "value": (512, 1),
                      "advantage_hidden": (3136, 512), "advantage": (512, 5)}


def test_plain_head_params_and_outputs_are_unchanged():
    obs = random_obs()
    for seed in (0, 3):
        before = PaperQNetwork(5).init(jax.random.key(seed), jnp.zeros((1, 4, 84, 84), jnp.uint8))
        after = init_params(jax.random.key(seed), 5)
        assert jax.tree.structure(before) == jax.tree.structure(after)
        assert all(jnp.array_equal(x, y) for x, y in zip(jax.tree.leaves(before), jax.tree.leaves(after)))
        p = perturbed(after)
        np.testing.assert_array_equal(QNetwork(5).apply(p, obs), PaperQNetwork(5).apply(p, obs))


def test_combine_streams_by_hand():
    value = jnp.array([[1.0], [2.0]])
    advantage = jnp.array([[1.0, 2.0, 3.0], [0.0, 0.0, 3.0]])  # means 2 and 1
    np.testing.assert_allclose(combine_streams(value, advantage), [[0.0, 1.0, 2.0], [1.0, 1.0, 4.0]])


def test_dueling_q_is_equation_9_of_the_streams():
    params = perturbed(init_params(jax.random.key(0), 5, dueling=True))
    obs = random_obs()
    q, state = QNetwork(5, dueling=True).apply(params, obs, capture_intermediates=True)
    p = params["params"]
    x = torso(p, obs)
    value = stream(p, "value_hidden", "value", x)
    advantage = stream(p, "advantage_hidden", "advantage", x)
    assert value.shape == (6, 1) and advantage.shape == (6, 5)
    # The streams Flax computed are the ones recomputed here ...
    np.testing.assert_allclose(state["intermediates"]["value"]["__call__"][0], value, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(state["intermediates"]["advantage"]["__call__"][0], advantage,
                               rtol=1e-4, atol=1e-5)
    # ... and Q joins them by equation (9), with the advantages centred on their mean.
    np.testing.assert_allclose(q, value + advantage - advantage.mean(-1, keepdims=True), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose((q - value).mean(-1), 0.0, atol=1e-5)
    assert float(jnp.abs(advantage.mean(-1)).min()) > 1e-3  # the centring did something


def test_dueling_he_initialisation():
    p = init_params(jax.random.key(0), 5, dueling=True)["params"]
    for name in ("value_hidden", "advantage_hidden"):
        assert abs(float(p[name]["kernel"].std()) / np.sqrt(2 / 3136) - 1) < 0.02
    assert abs(float(p["advantage"]["kernel"].std()) / np.sqrt(2 / 512) - 1) < 0.1
    assert all((layer["bias"] == 0).all() for layer in p.values())
    # The two streams start from different draws.
    assert not jnp.array_equal(p["value_hidden"]["kernel"], p["advantage_hidden"]["kernel"])


def test_head_of_and_the_cached_networks():
    assert head_of(jax.eval_shape(lambda: init_params(jax.random.key(0), 5))) == Head(5, False)
    assert head_of(jax.eval_shape(lambda: init_params(jax.random.key(0), 2, dueling=True))) == Head(2, True)
    template = jax.eval_shape(lambda k: init_params(k, 7, dueling=True), jax.random.key(0))
    assert head_of(template) == Head(7, True)
    with pytest.raises(ValueError, match="not Q-network params"):
        head_of({"params": {"Conv_0": {}}})
    assert q_network(5) is q_network(5, dueling=False) is q_network(np.int64(5), 0)
    assert q_network(5, dueling=True) is q_network(5, True) and q_network(5, True) != q_network(5)
    state = create_state(jax.random.key(0), 5, dueling=True)
    assert state.apply_fn == q_network(5, True).apply and head_of(state.params) == Head(5, True)
    assert head_of(create_state(jax.random.key(0), 5).params) == Head(5, False)


# -- the update ------------------------------------------------------------------------------


def test_a_jitted_ddqn_update_with_the_dueling_head_lowers_the_loss():
    r = np.random.default_rng(0)
    batch = Batch(obs=jnp.asarray(r.integers(0, 256, (32, 4, 84, 84), dtype=np.uint8)),
                  action=jnp.asarray(r.integers(0, 5, 32, dtype=np.int32)),
                  reward=jnp.asarray(r.normal(size=32).astype(np.float32)),
                  next_obs=jnp.asarray(r.integers(0, 256, (32, 4, 84, 84), dtype=np.uint8)),
                  done=jnp.asarray((r.random(32) < 0.1).astype(np.float32)),
                  horizon=jnp.ones(32, jnp.int32))
    state = create_state(jax.random.key(0), 5, variant="ddqn", dueling=True)
    start = state.params
    losses = []
    for _ in range(30):
        state, m = update(state, batch)
        losses.append(float(m["loss"]))
    assert np.isfinite(losses).all()
    assert np.mean(losses[-3:]) < 0.5 * np.mean(losses[:3]), losses
    for layer in ("value", "advantage", "value_hidden", "advantage_hidden", "Conv_0"):
        assert not jnp.array_equal(state.params["params"][layer]["kernel"], start["params"][layer]["kernel"])


# -- files -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def params_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("params")
    files = {}
    for dueling in (False, True):
        files[dueling] = d / f"{'dueling' if dueling else 'plain'}.msgpack"
        save_params(files[dueling], init_params(jax.random.key(0), 5, dueling=dueling))
    return files


def test_load_params_reads_the_head_and_refuses_the_other(params_files):
    plain, dueling = params_files[False], params_files[True]
    assert head_of(load_params(plain)) == Head(5, False) and head_of(load_params(dueling)) == Head(5, True)
    assert head_of(load_params(dueling, 5, dueling=True)) == Head(5, True)
    assert head_of(load_params(plain, 5, dueling=False)) == Head(5, False)
    with pytest.raises(FileError) as e:
        load_params(dueling, 5, dueling=False)
    assert str(e.value) == f"{dueling}: {DUELING_TO_PLAIN}"
    with pytest.raises(FileError) as e:
        load_params(plain, dueling=True)
    assert str(e.value) == f"{plain}: {PLAIN_TO_DUELING}"
    with pytest.raises(FileError, match="params are for 5 actions, but the action set has 7"):
        load_params(dueling, 7)


def test_a_learner_checkpoint_of_one_head_is_refused_by_the_other(tmp_path):
    replay = ReplayBuffer(64, (4, 84, 84), 0)
    for saved in (True, False):
        run = tmp_path / f"saved-dueling-{saved}"
        save_checkpoint(run, 10, create_state(jax.random.key(0), 5, dueling=saved), replay, {}, {})
        with pytest.raises(FileError) as e:
            load_checkpoint(run, create_state(jax.random.key(1), 5, dueling=not saved), replay)
        assert str(e.value) == f"{run}/checkpoint/step-0000000010/learner.msgpack: " + (
            DUELING_TO_PLAIN if saved else PLAIN_TO_DUELING)
        loaded = load_checkpoint(run, create_state(jax.random.key(1), 5, dueling=saved), replay)
        assert head_of(loaded["learner"].params) == Head(5, saved)


@pytest.mark.parametrize("saved", [True, False])
def test_evaluate_refuses_a_run_whose_params_and_config_disagree(tmp_path, capsys, saved):
    run = tmp_path / "run"
    run.mkdir()
    write_config(run, Config(env="corridor", dueling=not saved))
    save_params(run / "params.msgpack", init_params(jax.random.key(0), 2, dueling=saved))
    assert evaluate_main([str(run), "--episodes", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {run / 'params.msgpack'}: {DUELING_TO_PLAIN if saved else PLAIN_TO_DUELING}"]


@pytest.mark.parametrize("dueling", [False, True])
def test_evaluate_plays_a_bare_params_file_of_either_head(params_files, capsys, dueling):
    argv = [str(params_files[dueling]), "--episodes", "1", "--stall-steps", "10", "--json"]
    assert evaluate_main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["policy"] == "params" and result["per_episode"][0]["length"] >= 10


# -- runs ------------------------------------------------------------------------------------

# Bookkeeping (resume, the head's refusal): the small network with the dueling head.
CORRIDOR = ["--env", "corridor", "--dueling", "--network", "small", "--variant", "ddqn", "--buffer-size", "400",
            "--learning-starts", "40", "--target-every", "25", "--epsilon-schedule", "linear",
            "--epsilon-steps", "150", "--checkpoint-every", "1000", "--seed", "2", "--no-progress"]


def learner_of(run_dir, dueling=True):
    template = create_state(jax.random.key(0), 2, target_every=25, dueling=dueling, features=FEATURES["small"])
    return load_checkpoint(run_dir, template, ReplayBuffer(400, (4, 84, 84), 0))["learner"]


def test_a_dueling_corridor_run_resumes_exactly(tmp_path, capsys):
    one, split = tmp_path / "one", tmp_path / "split"
    assert train_main([*CORRIDOR, "--run-dir", str(one), "--total-steps", "200"]) == 0
    assert train_main([*CORRIDOR, "--run-dir", str(split), "--total-steps", "100"]) == 0
    assert train_main(["--resume", str(split), "--total-steps", "200", "--no-progress"]) == 0
    assert json.loads((split / "config.json").read_text())["config"]["dueling"] is True

    assert head_of(load_params(one / "params.msgpack", 2, dueling=True)) == Head(2, True, FEATURES["small"])
    assert (one / "params.msgpack").read_bytes() == (split / "params.msgpack").read_bytes()
    a, b = untimed(rows(one)), untimed(rows(split))
    assert len(a) == len(b) >= 5 and a == b
    la, lb = learner_of(one), learner_of(split)
    assert int(la.step) == int(lb.step) > 100
    assert all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(la), jax.tree.leaves(lb)))

    # The run evaluates through the command line with its own head; the same run resumed
    # under a config that asks for the plain head is refused with one line, and left alone.
    capsys.readouterr()
    assert evaluate_main([str(one), "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == "params"
    plain = tmp_path / "plain"
    shutil.copytree(one, plain)
    record = json.loads((plain / "config.json").read_text())
    record["config"]["dueling"] = False
    (plain / "config.json").write_text(json.dumps(record))
    assert train_main(["--resume", str(plain), "--total-steps", "260", "--no-progress"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"error: {plain}/checkpoint/step-0000000200/learner.msgpack: {DUELING_TO_PLAIN}")
