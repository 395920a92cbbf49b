"""Evaluation during training (--eval-every): the schedule, the rows, the best snapshot, resume."""

import csv
import json
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np
import pytest
from flax import serialization
from runs import ROOT, corridor, rows, untimed

from jax_mario.cli.evaluate import evaluate_main
from jax_mario.cli.export import export_main
from jax_mario.cli.train import train_main
from jax_mario.config import Config
from jax_mario.envs.corridor import Corridor
from jax_mario.envs.mario import make_env
from jax_mario.learner.networks import init_params, q_network
from jax_mario.playback.episodes import episode_rngs, play
from jax_mario.storage import rundir
from jax_mario.training import evaluation

# The corridor, small and quick: it learns to walk right within a few hundred agent steps.
CORRIDOR = corridor(1)
RIGHT, LEFT = 1, 0


def constant_q(action: int):
    """A hand-made Q-function whose greedy action is always ``action`` (of the corridor's two)."""
    return lambda params, obs: jax.numpy.tile(jax.numpy.eye(2)[action], (obs.shape[0], 1))


def corridor_oracle(epsilon: float, rng: np.random.Generator, greedy: int, length: int = 6, max_steps: int = 20):
    """An episode of the corridor played by hand: each step a uniform draw, then the random action if it
    explores (play's order of draws); the row play returns."""
    pos, t, reward = 1, 0, 0.0
    while True:
        action = int(rng.integers(2)) if rng.random() < epsilon else greedy
        pos, t = pos + (1 if action == RIGHT else -1), t + 1
        if pos in (0, length - 1) or t >= max_steps:
            reward = 1.0 if pos == length - 1 else 0.1 if pos == 0 else 0.0
            return {"reward": reward, "flag_get": pos == length - 1, "length": t}


def eval_rows(run_dir) -> list[dict]:
    with open(run_dir / "evaluations.csv", newline="") as f:
        return list(csv.DictReader(f))


def untimed_evals(run_dir) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("wall_seconds", "eval_seconds")} for r in eval_rows(run_dir)]


def test_due_falls_on_the_first_step_at_or_past_each_multiple():
    steps = list(range(0, 61, 3))  # three environments: the loop steps 3 agent steps at a time
    hits = [b for a, b in zip(steps, steps[1:]) if evaluation.due(a, b, 10)]
    assert hits == [12, 21, 30, 42, 51, 60]
    assert not any(evaluation.due(a, b, None) for a, b in zip(steps, steps[1:]))


@pytest.mark.parametrize("slots", [1, 3, 7])
def test_play_matches_episodes_played_by_hand(slots):
    epsilons = [0.0, 0.5, 0.5, 0.9, 1.0, 0.3, 0.5]
    envs = [Corridor() for _ in range(slots)]
    with ThreadPoolExecutor(2) as pool:
        got = play(envs, constant_q(RIGHT), {}, epsilons, episode_rngs((7, 1, 40), len(epsilons)), pool)
    want = [corridor_oracle(e, rng, RIGHT) for e, rng in zip(epsilons, episode_rngs((7, 1, 40), len(epsilons)))]
    assert [{k: r[k] for k in ("reward", "flag_get", "length")} for r in got] == want
    assert got[0] == {"reward": 1.0, "max_x_pos": 5, "flag_get": True, "length": 4}  # greedy: four steps right
    assert len({r["length"] for r in got}) > 2  # the draws did matter


def test_following_the_greedy_leader_plays_the_same_episodes_on_the_emulator():
    """Epsilon episodes begin from the greedy episode's save state where they part from it; with no
    epsilon-0 episode (1e-12 never explores) each plays from the level start. Same rows either way."""
    net = q_network(5)
    params = init_params(jax.random.key(3), 5)
    envs = [make_env(stall_steps=30) for _ in range(3)]
    q_fn = jax.jit(net.apply)
    for env in envs:
        env.reset()
    led = play(envs, q_fn, params, [0.0, 0.1, 0.1, 0.1], episode_rngs((0, 1, 5), 4))
    alone = play(envs, q_fn, params, [1e-12, 0.1, 0.1, 0.1], episode_rngs((0, 1, 5), 4))
    for env in envs:
        env.close()
    assert led == alone
    assert len({(r["length"], r["max_x_pos"]) for r in led}) > 1  # some parted from the greedy episode


def test_rows_and_best_snapshot_of_hand_made_policies(tmp_path):
    config = Config(env="corridor", eval_every=10, eval_episodes=4, eval_epsilon=0.0, seed=3, network="small")
    policies = iter([LEFT, RIGHT, LEFT, RIGHT])
    ev = evaluation.Evaluation(config, tmp_path, lambda params, obs: constant_q(params["a"])(params, obs))
    try:
        got = [ev.evaluate({"a": next(policies), "k": k}, 10 * k, k, 1.0 * k) for k in (1, 2, 3, 4)]
    finally:
        ev.close()
    left = {"greedy_flag": 0, "greedy_max_x": 1, "win_rate": 0.0, "mean_max_x": 1.0, "best_max_x": 1}
    right = {"greedy_flag": 1, "greedy_max_x": 5, "win_rate": 1.0, "mean_max_x": 5.0, "best_max_x": 5}
    for row, want, k in zip(got, (left, right, left, right), (1, 2, 3, 4)):
        assert {key: row[key] for key in want} == want
        assert (row["agent_steps"], row["episodes"], row["wall_seconds"]) == (10 * k, k, k)
    assert [int(r["agent_steps"]) for r in eval_rows(tmp_path)] == [10, 20, 30, 40]
    # Best: the first right-walking one; the second only ties it. Clear: the latest greedy clear.
    assert rundir.read_best(tmp_path)["agent_steps"] == 20
    assert serialization.msgpack_restore((tmp_path / "best.msgpack").read_bytes()) == {"a": RIGHT, "k": 2}
    assert rundir.read_best(tmp_path, "clear") == got[3]
    assert serialization.msgpack_restore((tmp_path / "clear.msgpack").read_bytes()) == {"a": RIGHT, "k": 4}
    assert ev.state() == {"rows": 4, "best": got[1], "last": got[3],
                          "seconds": pytest.approx(sum(r["eval_seconds"] for r in got)),
                          "first_clear": 20}  # the first greedy clear: where --demo-anneal begins


def test_the_schedule_with_several_envs_and_updates_per_call_and_nothing_enters_training(tmp_path):
    flags = [*CORRIDOR, "--num-envs", "3", "--updates-per-call", "2", "--total-steps", "60"]
    assert train_main([*flags, "--run-dir", str(tmp_path / "plain")]) == 0
    assert train_main([*flags, "--run-dir", str(tmp_path / "eval"), "--eval-every", "10"]) == 0
    evals, episodes = eval_rows(tmp_path / "eval"), rows(tmp_path / "eval")
    assert [int(r["agent_steps"]) for r in evals] == [12, 21, 30, 42, 51, 60]
    # Each row counts the training episodes that ended by its step, and none of its own.
    for r in evals:
        assert int(r["episodes"]) == sum(int(e["agent_steps"]) <= int(r["agent_steps"]) for e in episodes)
    assert untimed(episodes) == untimed(rows(tmp_path / "plain"))
    events = b"".join(f.read_bytes() for f in (tmp_path / "eval" / "tb").glob("events.out.tfevents.*"))
    assert all(f"eval/{name}".encode() in events for name in ("win_rate", "mean_max_x", "greedy_max_x"))
    assert (tmp_path / "eval" / "params.msgpack").read_bytes() == (tmp_path / "plain" / "params.msgpack").read_bytes()


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """A corridor run of 400 agent steps evaluated every 50, in one go."""
    d = tmp_path_factory.mktemp("eval") / "one"
    assert train_main([*CORRIDOR, "--run-dir", str(d), "--total-steps", "400", "--eval-every", "50",
                       "--checkpoint-every", "100"]) == 0
    return d


def test_best_msgpack_holds_the_params_of_the_best_row(learned, tmp_path):
    evals = eval_rows(learned)
    scores = [(float(r["win_rate"]), float(r["mean_max_x"])) for r in evals]
    first_best = evals[scores.index(max(scores))]
    best = rundir.read_best(learned)
    assert best["agent_steps"] == int(first_best["agent_steps"]) and best["win_rate"] == 1.0
    assert 50 < best["agent_steps"] < 400  # it learned during the run
    # The run is deterministic: trained to that step alone, its params are best.msgpack.
    assert train_main([*CORRIDOR, "--run-dir", str(tmp_path / "to-best"), "--total-steps",
                       str(best["agent_steps"])]) == 0
    assert (tmp_path / "to-best" / "params.msgpack").read_bytes() == (learned / "best.msgpack").read_bytes()


def test_clear_msgpack_holds_the_params_of_the_latest_greedy_clear(learned, tmp_path):
    clears = [r for r in eval_rows(learned) if r["greedy_flag"] == "1"]
    clear = rundir.read_best(learned, "clear")
    assert clears and clear["agent_steps"] == int(clears[-1]["agent_steps"]) and clear["greedy_flag"] == 1
    assert train_main([*CORRIDOR, "--run-dir", str(tmp_path / "to-clear"), "--total-steps",
                       str(clear["agent_steps"])]) == 0
    assert (tmp_path / "to-clear" / "params.msgpack").read_bytes() == (learned / "clear.msgpack").read_bytes()


def test_a_run_killed_between_evaluations_resumes_to_the_same_rows(learned, tmp_path):
    d = tmp_path / "killed"
    cmd = [sys.executable, str(ROOT / "bin" / "train.py"), *CORRIDOR, "--run-dir", str(d), "--total-steps", "400",
           "--eval-every", "50", "--checkpoint-every", "100"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 900  # a bound against a hang, not a timing: contention only slows the run to its kill
    # Past the checkpoint at step 100 and at least one evaluation after it: SIGKILL, no checkpoint of its own.
    while time.time() < deadline and proc.poll() is None:
        if (d / "checkpoint" / "latest").exists() and (d / "evaluations.csv").exists() and len(eval_rows(d)) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run ended before it was killed: nothing was resumed"
    killed_at = len(eval_rows(d))
    assert killed_at >= 3
    assert train_main(["--resume", str(d), "--no-progress"]) == 0
    assert untimed_evals(d) == untimed_evals(learned)
    assert untimed(rows(d)) == untimed(rows(learned))
    for name in ("params.msgpack", "best.msgpack", "clear.msgpack"):
        assert (d / name).read_bytes() == (learned / name).read_bytes()
    for which in ("best", "clear"):  # the rows, but for their wall-clock seconds
        assert rundir.read_best(d, which)["agent_steps"] == rundir.read_best(learned, which)["agent_steps"]


def test_evaluate_plays_the_best_params(learned, capsys):
    assert evaluate_main([str(learned), "--params", "best", "--episodes", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["win_rate"] == 1.0
    assert evaluate_main([str(learned), "--params", "clear", "--episodes", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["win_rate"] == 1.0  # greedy: it clears, as its row says


def test_an_exported_agent_plays_as_its_run_with_its_config_beside_it(learned, tmp_path, capsys):
    out = tmp_path / "models" / "corridor.msgpack"
    assert export_main([str(learned), "--params", "best", "--out", str(out)]) == 0
    capsys.readouterr()
    assert out.read_bytes() == (learned / "best.msgpack").read_bytes()
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["config"] == json.loads((learned / "config.json").read_text())["config"]
    assert record["model"]["agent_steps"] == rundir.read_best(learned)["agent_steps"]
    # The corridor is no default: only the config beside the file makes it playable, as its run plays it.
    flags = ["--episodes", "3", "--epsilon", "0.3", "--seed", "4", "--json"]
    assert evaluate_main([str(out), *flags]) == 0
    shipped = json.loads(capsys.readouterr().out)
    assert evaluate_main([str(learned), "--params", "best", *flags]) == 0
    from_run = json.loads(capsys.readouterr().out)
    assert shipped["per_episode"] == from_run["per_episode"] and shipped["win_rate"] == from_run["win_rate"]
    assert export_main([str(learned), "--params", "last", "--out", str(tmp_path / "last.msgpack")]) == 0
    assert json.loads((tmp_path / "last.json").read_text())["model"]["agent_steps"] == 400
    assert export_main([str(learned), "--params", "clear", "--out", str(tmp_path / "clear.msgpack")]) == 0
    chosen = json.loads((tmp_path / "clear.json").read_text())["model"]
    assert chosen["chosen_by"] == rundir.read_best(learned, "clear") and chosen["chosen_by"]["greedy_flag"] == 1
    assert (tmp_path / "clear.msgpack").read_bytes() == (learned / "clear.msgpack").read_bytes()


def test_an_exported_agent_records_the_figures_of_its_own_params_only(learned, tmp_path, capsys):
    """evaluate.py names the params it played (their sha256); export.py --figures keeps those results,
    without their episodes, beside the params they measured, and refuses any other's, writing nothing."""
    figures = {}
    for which, sticky in (("best", "0"), ("best", "0.25"), ("last", "0")):
        assert evaluate_main([str(learned), "--params", which, "--episodes", "2", "--epsilon", "0.3", "--seed", "5",
                              "--sticky", sticky, "--json"]) == 0
        figures[which, sticky] = tmp_path / f"{which}-{sticky}.json"
        figures[which, sticky].write_text(capsys.readouterr().out)
    out = tmp_path / "m" / "best.msgpack"
    assert export_main([str(learned), "--params", "best", "--out", str(out), "--figures",
                        str(figures["best", "0"]), str(figures["best", "0.25"])]) == 0
    assert "with 2 figures" in capsys.readouterr().out
    recorded = json.loads(out.with_suffix(".json").read_text())["model"]["figures"]
    measured = json.loads(figures["best", "0.25"].read_text())
    assert [f["sticky"] for f in recorded] == [0.0, 0.25] and "per_episode" not in recorded[1]
    assert {k: recorded[1][k] for k in ("win_rate", "win_rate_ci", "episodes", "seed", "epsilon")} == \
        {k: measured[k] for k in ("win_rate", "win_rate_ci", "episodes", "seed", "epsilon")}
    other = tmp_path / "n" / "best.msgpack"
    assert export_main([str(learned), "--params", "best", "--out", str(other), "--figures",
                        str(figures["last", "0"])]) == 1
    err = capsys.readouterr().err
    assert "measured other params" in err and err.count("\n") == 1 and not other.parent.exists()
    old = tmp_path / "old.json"  # a result from before evaluate.py named its params
    old.write_text(json.dumps({k: v for k, v in measured.items() if k != "params_sha256"}))
    assert export_main([str(learned), "--params", "best", "--out", str(other), "--figures", str(old)]) == 1
    assert "no params_sha256" in capsys.readouterr().err and not other.parent.exists()


def test_export_errors(tmp_path, capsys):
    d = tmp_path / "no-eval"
    assert train_main([*CORRIDOR, "--run-dir", str(d), "--total-steps", "40"]) == 0
    capsys.readouterr()
    assert export_main([str(d), "--out", str(tmp_path / "a.msgpack")]) == 1
    err = capsys.readouterr().err
    assert "best.msgpack: no such file" in err and err.count("\n") == 1 and not (tmp_path / "a.msgpack").exists()
    with pytest.raises(SystemExit) as e:
        export_main([str(d), "--params", "last", "--out", str(tmp_path / "a.pkl")])
    assert e.value.code == 2 and "ends in .msgpack" in capsys.readouterr().err
    assert export_main([str(tmp_path / "nowhere"), "--params", "last", "--out", str(tmp_path / "b.msgpack")]) == 1
    assert "no such file" in capsys.readouterr().err


def test_evaluate_best_of_a_run_without_one(tmp_path, capsys):
    d = tmp_path / "no-eval"
    assert train_main([*CORRIDOR, "--run-dir", str(d), "--total-steps", "40"]) == 0
    assert evaluate_main([str(d), "--params", "best"]) == 1
    assert "best.msgpack" in capsys.readouterr().err
    assert evaluate_main([str(d), "--params", "clear"]) == 1
    err = capsys.readouterr().err
    assert "clear.msgpack: no such file (no evaluation's greedy episode has reached the flag" in err
    assert err.count("\n") == 1
    assert export_main([str(d), "--params", "clear", "--out", str(tmp_path / "c.msgpack")]) == 1
    assert "cleared the level" in capsys.readouterr().err and not (tmp_path / "c.msgpack").exists()


@pytest.mark.parametrize("argv, message", [
    (["--eval-every", "0"], "--eval-every: must be >= 1"),
    (["--eval-episodes", "0"], "--eval-episodes: must be >= 1"),
    (["--eval-epsilon", "1.5"], "--eval-epsilon: must be in [0, 1]"),
    (["--eval-every", "often"], "--eval-every"),
])
def test_bad_evaluation_flags_exit_2(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_main([*argv, "--env", "corridor", "--run-dir", str(tmp_path / "x")])
    assert e.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_sticky_actions_repeat_the_previous_frames_buttons():
    """Machado et al. 2018's protocol: at every frame, with probability p, the previous frame's buttons.
    By hand: the same draws decide each frame's buttons, played one frame a step on a plain environment."""
    actions = [1, 3, 0, 1, 4, 1, 1, 2] * 4  # the paper's set: NOOP, right, A, right+A, right+A+B
    sticky = make_env(sticky=0.25)
    sticky.reset(seed=7)
    got = [int(sticky.step(a)[4]["x_pos"]) for a in actions]
    sticky.close()
    rng, last, frames = np.random.default_rng(7), 0, []
    for a in actions:
        for _ in range(4):
            last = last if rng.random() < 0.25 else a
            frames.append(last)
    assert frames != [a for a in actions for _ in range(4)]  # some frames kept the previous buttons

    def x_every_4th(frame_actions):
        env = make_env(frame_skip=1)
        env.reset()
        xs = [int(env.step(a)[4]["x_pos"]) for a in frame_actions][3::4]
        env.close()
        return xs

    assert got == x_every_4th(frames)
    assert got != x_every_4th([a for a in actions for _ in range(4)])  # the same actions without stickiness
    with pytest.raises(ValueError, match="sticky"):
        make_env(sticky=1.0)


def test_players_under_sticky_actions_are_seeded_by_the_episodes():
    config = Config(stall_steps=20)
    players = evaluation.Players(config, 2, sticky=0.25)
    params = init_params(jax.random.key(3), 5)
    try:
        assert all(env.sticky == 0.25 for env in players.envs)
        a = players.play(params, [0.0, 0.3, 0.3], (0, 2, 0))
        b = players.play(params, [0.0, 0.3, 0.3], (0, 2, 0))
    finally:
        players.close()
    assert a == b


def test_sticky_evaluation_during_training_plays_its_epsilon_episodes_under_sticky_actions(tmp_path):
    """--eval-sticky: the row's epsilon episodes are sticky Players' episodes of the evaluated params on
    their own stream, the greedy episode the deterministic emulator's; the same draws without sticky
    actions play other episodes."""
    from runs import train

    d = tmp_path / "sticky-eval"
    assert train(d, "--total-steps", "60", "--eval-every", "60", "--eval-episodes", "3", "--eval-sticky", "0.25",
                 "--stall-steps", "30", "--checkpoint-every", "1000") == 0
    with open(d / "evaluations.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    config = rundir.read_config(d)
    params = serialization.msgpack_restore((d / "params.msgpack").read_bytes())  # evaluated at the last step
    key = (config.seed, evaluation.DURING_STREAM, 60)
    sticky, plain = evaluation.Players(config, 3, sticky=0.25), evaluation.Players(config, 3)
    try:
        greedy = plain.play(params, [0.0], key)[0]
        explored = sticky.play(params, [0.02] * 3, (*key, evaluation.STICKY_STREAM))
        unstuck = plain.play(params, [0.02] * 3, (*key, evaluation.STICKY_STREAM))
    finally:
        sticky.close()
        plain.close()
    summary = evaluation.summarize(explored)
    assert (int(row["greedy_flag"]), int(row["greedy_max_x"])) == (int(greedy["flag_get"]), greedy["max_x_pos"])
    assert (float(row["win_rate"]), float(row["mean_max_x"])) == (summary["win_rate"], summary["mean_max_x_pos"])
    assert explored != unstuck


def test_the_corridor_refuses_a_sticky_evaluation(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_main([*CORRIDOR, "--eval-every", "100", "--eval-sticky", "0.25", "--run-dir", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "--eval-sticky" in err
    assert not (tmp_path / "x").exists()
