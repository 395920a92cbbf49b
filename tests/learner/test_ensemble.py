"""Snapshot ensembles (jax_mario.learner.ensemble, evaluate.py/perturb.py/export.py --ensemble): the mean of the
members' Q-values, checked by hand and against each member's own network; the stack on disk; the CLI."""

import csv
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from runs import corridor

from jax_mario.cli.evaluate import evaluate_main
from jax_mario.cli.export import export_main
from jax_mario.cli.perturb import perturb_main
from jax_mario.cli.train import train_main
from jax_mario.learner.ensemble import q_values, stack, unstack
from jax_mario.learner.networks import (
    Head,
    head_of,
    init_params,
    q_network,
    stacked_members,
)
from jax_mario.storage.checkpoint import load_params, save_params
from jax_mario.storage.files import FileError
from jax_mario.storage.shipped import load_policy
from jax_mario.training.evaluation import SNAPSHOTS, eval_name, snapshot_name

MODEL = Path(__file__).resolve().parents[2] / "models" / "ddqn-1-1.msgpack"
CORRIDOR = corridor(1)


def frames(n: int, seed: int = 0) -> jax.Array:
    return jnp.asarray(np.random.default_rng(seed).integers(0, 256, (n, 4, 84, 84), dtype=np.uint8))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A corridor run evaluated every 50 agent steps, keeping every greedy clear: its last, best and
    clear params differ."""
    d = tmp_path_factory.mktemp("ens") / "run"
    assert train_main([*CORRIDOR, "--run-dir", str(d), "--total-steps", "400", "--eval-every", "50",
                       "--keep-clears", "--keep-evals"]) == 0
    return d


def test_keep_clears_keeps_every_greedy_clear_with_its_row(run, capsys):
    with open(run / "evaluations.csv", newline="") as f:
        clears = [r for r in csv.DictReader(f) if r["greedy_flag"] == "1"]
    kept = sorted((run / SNAPSHOTS).glob("clear-*.msgpack"))
    assert len(clears) >= 2
    assert [p.stem for p in kept] == [snapshot_name(int(r["agent_steps"])) for r in clears]
    for path, row in zip(kept, clears):
        assert json.loads(path.with_suffix(".json").read_text())["agent_steps"] == int(row["agent_steps"])
    # A kept snapshot plays as it is, on its run's config (the corridor's: no default would do).
    assert evaluate_main([str(kept[0]), "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["win_rate"] == 1.0
    # clear.msgpack is the latest of them, and each holds the params of its own step.
    assert kept[-1].read_bytes() == (run / "clear.msgpack").read_bytes()
    assert len({p.read_bytes() for p in kept}) == len(kept)


def test_keep_evals_keeps_every_evaluation_clear_or_not_with_its_row(run):
    with open(run / "evaluations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    kept = sorted((run / SNAPSHOTS).glob("eval-*.msgpack"))
    assert len(rows) == 8 and [p.stem for p in kept] == [eval_name(50 * k) for k in range(1, 9)]
    assert {r["greedy_flag"] for r in rows} == {"0", "1"}  # members whether or not their greedy episode cleared
    for path, row in zip(kept, rows):
        assert json.loads(path.with_suffix(".json").read_text()) == json.loads(json.dumps(
            {k: json.loads(v) for k, v in row.items()}))
        if row["greedy_flag"] == "1":  # the same params as that step's clear snapshot
            clear = run / SNAPSHOTS / f"{snapshot_name(int(row['agent_steps']))}.msgpack"
            assert path.read_bytes() == clear.read_bytes()
    assert kept[-1].read_bytes() != kept[0].read_bytes()


def test_the_mean_of_two_members_that_differ_by_an_output_bias_is_shifted_by_half_of_it():
    """Q(s, a; theta) is linear in the last layer's bias: a member whose bias is d higher has Q higher by
    d, so the ensemble of the two sits d / 2 above the first, and its argmax follows."""
    a = init_params(jax.random.key(0), 5)
    d = jnp.array([0.0, 0.0, 0.0, 40.0, -2.0])
    b = jax.tree.map(lambda x: x, a)
    b["params"]["Dense_1"]["bias"] = a["params"]["Dense_1"]["bias"] + d
    obs = frames(6)
    qa = np.asarray(q_network(5).apply(a, obs))
    ens = np.asarray(jax.jit(q_values)(stack([a, b]), obs))
    np.testing.assert_allclose(ens, qa + np.asarray(d) / 2, rtol=1e-5, atol=1e-5)
    assert (ens.argmax(axis=1) == 3).all() and not (qa.argmax(axis=1) == 3).all()


@pytest.mark.parametrize("dueling", [False, True])
def test_an_ensemble_plays_the_mean_of_its_members_own_q_values(dueling):
    members = [init_params(jax.random.key(k), 5, dueling=dueling) for k in range(3)]
    obs = frames(4, seed=1)
    own = [np.asarray(q_network(5, dueling).apply(m, obs)) for m in members]
    stacked = stack(members)
    assert head_of(stacked) == Head(5, dueling) and stacked_members(stacked) == 3 and stacked_members(members[0]) == 0
    np.testing.assert_allclose(np.asarray(q_values(stacked, obs)), np.mean(own, axis=0), rtol=1e-5, atol=1e-5)
    # One member is that member, to the bit; a stack comes apart into its members.
    np.testing.assert_array_equal(np.asarray(q_values(stack(members[:1]), obs)), own[0])
    for got, want in zip(unstack(stacked), members):
        jax.tree.map(np.testing.assert_array_equal, got, want)


def test_members_of_different_networks_do_not_stack():
    # The members' shapes are all a stack checks (jax.eval_shape: nothing computed or compiled).
    plain = jax.eval_shape(lambda: init_params(jax.random.key(0), 5))
    dueling = jax.eval_shape(lambda: init_params(jax.random.key(1), 5, dueling=True))
    with pytest.raises(ValueError, match="member 2 is not the same network as member 1 "
                                         r"\(dueling head, 5 actions against plain head, 5 actions\)"):
        stack([plain, dueling])
    with pytest.raises(ValueError, match="member 2 is not the same network .*3 actions"):
        stack([plain, jax.eval_shape(lambda: init_params(jax.random.key(2), 3))])
    with pytest.raises(ValueError, match="member 1 is itself a stack"):
        stack([jax.eval_shape(stack, [plain, plain]), plain])


def test_a_stack_is_one_msgpack_file_that_loads_checked(tmp_path):
    members = [init_params(jax.random.key(k), 5, dueling=True) for k in range(2)]
    save_params(tmp_path / "ens.msgpack", stack(members))
    loaded = load_params(tmp_path / "ens.msgpack", 5, True)
    assert stacked_members(loaded) == 2
    for got, want in zip(unstack(loaded), members):
        jax.tree.map(np.testing.assert_array_equal, got, want)
    with pytest.raises(FileError, match="dueling head, but the config asks for the plain one"):
        load_params(tmp_path / "ens.msgpack", 5, False)
    with pytest.raises(FileError, match="params are for 5 actions, but the action set has 7"):
        load_params(tmp_path / "ens.msgpack", 7)
    save_params(tmp_path / "odd.msgpack", {"params": {**stack(members)["params"],
                                                       "Conv_0": members[0]["params"]["Conv_0"]}})
    with pytest.raises(FileError, match="Conv_0/(bias|kernel) has shape .*a stack of 2 dueling Q-network"):
        load_params(tmp_path / "odd.msgpack")


def test_load_policy_stacks_the_source_with_each_listed_file(run):
    params = load_policy(run / "params.msgpack", 2, False, [run / "best.msgpack", run / "clear.msgpack"])
    want = [load_params(run / f, 2, False) for f in ("params.msgpack", "best.msgpack", "clear.msgpack")]
    for got, w in zip(unstack(params), want):
        jax.tree.map(np.testing.assert_array_equal, got, w)
    # An ensemble file listed again adds its members one by one.
    save_params(run.parent / "two.msgpack", stack(want[:2]))
    assert stacked_members(load_policy(run / "clear.msgpack", 2, False, [run.parent / "two.msgpack"])) == 3
    assert load_policy(run / "best.msgpack", 2, False) is not None


def test_an_exported_ensemble_plays_as_the_same_members_listed(run, tmp_path, capsys):
    out = tmp_path / "ens.msgpack"
    members = [str(run / "best.msgpack"), str(run / "clear.msgpack")]
    assert export_main([str(run), "--params", "last", "--ensemble", *members, "--out", str(out)]) == 0
    assert "stacked with 2 more" in capsys.readouterr().out
    assert stacked_members(load_params(out)) == 3
    record = json.loads(out.with_suffix(".json").read_text())["model"]
    assert [m["path"] for m in record["ensemble"]] == members and record["params"] == "last"
    # The evaluation row kept beside each (best.json, clear.json) says why it was chosen.
    assert [m["chosen_by"] for m in record["ensemble"]] == [json.loads((run / f).read_text())
                                                          for f in ("best.json", "clear.json")]
    flags = ["--episodes", "4", "--epsilon", "0.3", "--seed", "4", "--json"]
    assert evaluate_main([str(out), *flags]) == 0
    shipped = json.loads(capsys.readouterr().out)
    assert evaluate_main([str(run), "--ensemble", *members, *flags]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert shipped["per_episode"] == listed["per_episode"] and listed["ensemble"] == members
    # The members listed and the exported stack are the same params by their digest: a figure of the one
    # is recorded beside the other (bin/export.py --figures).
    assert shipped["params_sha256"] == listed["params_sha256"]


def test_an_ensemble_of_a_runs_kept_clears_records_why_each_was_chosen(run, tmp_path, capsys):
    kept = sorted((run / SNAPSHOTS).glob("clear-*.msgpack"))
    out = tmp_path / "clears.msgpack"
    assert export_main([str(run), "--params", "clear", "--ensemble", *map(str, kept[:-1]), "--out", str(out)]) == 0
    assert stacked_members(load_params(out)) == len(kept)
    members = json.loads(out.with_suffix(".json").read_text())["model"]["ensemble"]
    assert [m["chosen_by"] for m in members] == [json.loads(p.with_suffix(".json").read_text()) for p in kept[:-1]]
    assert all(m["chosen_by"]["greedy_flag"] == 1 for m in members)


def test_the_shipped_agent_twice_is_the_shipped_agent(capsys):
    """Two copies of one network average to that network: on the real emulator, the same greedy clear."""
    flags = ["--episodes", "1", "--epsilon", "0", "--json"]
    assert evaluate_main([str(MODEL), *flags]) == 0
    alone = json.loads(capsys.readouterr().out)
    assert evaluate_main([str(MODEL), "--ensemble", str(MODEL), *flags]) == 0
    twice = json.loads(capsys.readouterr().out)
    assert twice["per_episode"] == alone["per_episode"] and twice["win_rate"] == 1.0


def test_ensemble_errors_are_one_line(run, tmp_path, capsys):
    # The corridor's network (the plain head, 2 actions) cannot join the shipped agent's: exit 1, naming it.
    assert evaluate_main([str(MODEL), "--ensemble", str(run / "best.msgpack"), "--episodes", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "best.msgpack" in err and "plain head" in err
    assert perturb_main([str(MODEL), "--ensemble", str(tmp_path / "missing.msgpack")]) == 1
    assert capsys.readouterr().err.count("\n") == 1
    for extra in (["--random"], ["--save"]):
        with pytest.raises(SystemExit) as e:
            evaluate_main([*([] if extra == ["--random"] else [str(run)]), "--ensemble", str(MODEL), *extra])
        err = capsys.readouterr().err
        assert e.value.code == 2 and err.count("\n") == 1 and "--ensemble" in err
