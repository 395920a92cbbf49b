"""Several environments and the two loops, on the real emulator: the same run whichever way
the actors run, transitions kept apart per environment, acting one update call behind when
overlapped, exact resume of all of it (after Ctrl-C and after a dead worker too), and the
train benchmark's arithmetic."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
import runs
from runs import ROOT

from jax_mario.cli.bench import main as bench_main
from jax_mario.cli.train import report, train_main
from jax_mario.config import Config
from jax_mario.learner.networks import FEATURES
from jax_mario.learner.updates import create_state
from jax_mario.replay.frames import FrameReplayBuffer
from jax_mario.storage.checkpoint import load_checkpoint
from jax_mario.training.trainer import Trainer

SMALL = [*runs.SMALL, "--checkpoint-every", "1000", "--num-envs", "2"]


def train(run_dir, *flags) -> int:
    return runs.train(run_dir, *flags, small=SMALL)


def rows(run_dir):
    return runs.untimed(runs.rows(run_dir))


def same_tree(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) > 0 and all(np.array_equal(x, y) for x, y in zip(la, lb))


def test_threads_and_processes_give_the_same_run(tmp_path):
    assert train(tmp_path / "threads", "--total-steps", "400", "--actors", "threads") == 0
    assert train(tmp_path / "processes", "--total-steps", "400", "--actors", "processes") == 0
    a, b = rows(tmp_path / "threads"), rows(tmp_path / "processes")
    assert len(a) >= 3 and a == b
    assert sum(int(r["length"]) for r in a) <= 400 and int(a[-1]["agent_steps"]) <= 400
    params = [(tmp_path / kind / "params.msgpack").read_bytes() for kind in ("threads", "processes")]
    assert params[0] == params[1]


def test_the_run_does_not_depend_on_a_second_cpu_device(tmp_path):
    # In this process the overlapped loop acts on a second CPU device (conftest); a process
    # whose JAX started first has one device, shared by acting and learning.
    # The corridor: the devices, not the emulator, are the question.
    assert train(tmp_path / "two", "--env", "corridor", "--total-steps", "200") == 0
    code = ("import sys, jax; assert len(jax.devices()) == 1; from jax_mario.cli.train import train_main; "
            "sys.exit(train_main(sys.argv[1:]))")
    subprocess.run([sys.executable, "-c", code, *SMALL, "--env", "corridor", "--run-dir", str(tmp_path / "one"),
                    "--total-steps", "200"], cwd=ROOT, check=True, capture_output=True)
    assert rows(tmp_path / "one") == rows(tmp_path / "two") and len(rows(tmp_path / "one")) >= 1
    assert (tmp_path / "one" / "params.msgpack").read_bytes() == (tmp_path / "two" / "params.msgpack").read_bytes()


def test_two_environments_keep_their_transitions_apart(tmp_path):
    # No learning: epsilon stays 1, so the two environments play different random actions.
    config = Config(num_envs=2, buffer_size=300, replay="stacks", stall_steps=8, learning_starts=10**6, network="small",
                    total_steps=200, checkpoint_every=10**6, seed=3)
    t = Trainer(config, tmp_path / "run", progress_bar=False)
    try:
        for _ in range(100):
            t.step()
        assert t.p.steps == 200 and len(t.replay) == 200
        assert not np.array_equal(t.obs[0], t.obs[1])
        # Within one environment's stream the next state is the state shifted by one frame;
        # a transition stitched from the two environments would break that.
        obs, next_obs = t.replay.obs[:200], t.replay.next_obs[:200]
        assert np.array_equal(obs[:, 1:], next_obs[:, :-1])
        assert t.p.episodes >= 1  # an episode boundary (a reset stack) is among the transitions
    finally:
        t.close()


@pytest.mark.parametrize("loop", ["overlapped", "sequential"])
def test_acting_params_lag_one_update_call_when_overlapped(tmp_path, loop):
    config = Config(env="corridor", loop=loop, num_envs=2, buffer_size=200, batch_size=8, learning_starts=8,
                    network="small",
                    train_every=2, checkpoint_every=10**6, seed=0)
    t = Trainer(config, tmp_path / loop, progress_bar=False)
    try:
        calls = 0
        for _ in range(30):
            before, acting_before, updates = t.learner.params, t.agent.acting, t.p.updates
            t.step()  # 2 agent steps: one update call once learning has started
            if t.p.updates == updates:
                assert same_tree(t.agent.acting, acting_before)
                continue
            calls += 1
            assert not same_tree(t.learner.params, before)
            assert same_tree(t.agent.acting, before if loop == "overlapped" else t.learner.params)
        assert calls >= 20
    finally:
        t.close()


def test_resume_equals_one_go_with_two_environments_overlapped(tmp_path):
    one, split = tmp_path / "one", tmp_path / "split"
    flags = ("--env", "corridor", "--loop", "overlapped", "--n-step", "2", "--replay", "frames")  # the loop, not the game
    # Split at 244: both corridors are then inside an episode (5 and 2 steps in), their stacks mid-way.
    assert train(one, "--total-steps", "488", *flags) == 0
    assert train(split, "--total-steps", "244", *flags) == 0
    template = create_state(jax.random.key(0), 2, target_every=50, features=FEATURES["small"])  # left, right
    mid = load_checkpoint(split, template, FrameReplayBuffer(300, (4, 84, 84), 0))
    assert all(e["actions"] for e in mid["progress"]["envs"]), "both environments should be inside an episode"
    assert mid["acting"] is not None and not same_tree(mid["acting"], mid["learner"].params)
    assert train_main(["--resume", str(split), "--total-steps", "488", "--no-progress"]) == 0

    assert rows(one) == rows(split) and len(rows(one)) >= 3
    assert (one / "params.msgpack").read_bytes() == (split / "params.msgpack").read_bytes()
    a = load_checkpoint(one, template, FrameReplayBuffer(300, (4, 84, 84), 0))
    b = load_checkpoint(split, template, FrameReplayBuffer(300, (4, 84, 84), 0))
    assert same_tree(a["learner"], b["learner"]) and same_tree(a["acting"], b["acting"])
    untimed = lambda progress: [{k: v for k, v in e.items() if k != "wall"} for e in progress["envs"]]  # noqa: E731
    assert untimed(a["progress"]) == untimed(b["progress"])


def test_resume_refuses_another_number_of_environments(tmp_path, capsys):
    assert train(tmp_path / "run", "--total-steps", "40") == 0
    record = json.loads((tmp_path / "run" / "config.json").read_text())
    record["config"]["num_envs"] = 3
    (tmp_path / "run" / "config.json").write_text(json.dumps(record))
    assert train_main(["--resume", str(tmp_path / "run"), "--total-steps", "80", "--no-progress"]) == 1
    assert "holds 2 environments' episodes, the config 3" in capsys.readouterr().err


def test_bench_train_reports_figures_against_its_bound(capsys):
    assert bench_main(["train", "--num-envs", "2", "--train-every", "4", "--steps", "40", "--rounds", "1",
                       "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    actors, learner = res["actors_steps_per_s"], res["learner_updates_per_s"]
    assert actors > 0 and learner > 0
    assert res["bound_steps_per_s"] == pytest.approx(min(actors, 4 * learner))
    assert res["in_turn_steps_per_s"] == pytest.approx(1 / (1 / actors + 1 / (4 * learner)))
    for loop in ("overlapped", "sequential"):
        assert res[f"{loop}_ratio"] == pytest.approx(res[f"{loop}_steps_per_s"] / res["bound_steps_per_s"])
    assert res["ratio"] == res["overlapped_ratio"]  # the headline: the default loop against the bound
    assert res["in_turn_ratio"] == pytest.approx(res["overlapped_steps_per_s"] / res["in_turn_steps_per_s"])


def test_bench_actors_and_learner_have_a_headline_ratio(capsys):
    assert bench_main(["actors", "--num-envs", "2", "--steps", "20", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["ratio"] == max(res["threads_ratio"], res["processes_ratio"])
    assert res["ratio"] == pytest.approx(res[f"{res['best']}_steps_per_s"] / res["one_env_steps_per_s"])


def test_ctrl_c_with_process_actors_checkpoints_and_resumes(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, workers included: the run must
    still stop at a step boundary with a checkpoint, and resume from it."""
    d = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "bin" / "train.py"), *SMALL, "--actors", "processes", "--run-dir", str(d),
           "--total-steps", "100000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 180
    while time.time() < deadline and not ((d / "episodes.csv").exists() and len(rows(d)) >= 1):
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert f"--resume {d}" in err
    stopped = int((d / "checkpoint" / "latest").read_text().split("-")[1])
    assert 0 < stopped < 100000
    assert train_main(["--resume", str(d), "--total-steps", str(stopped + 20), "--no-progress"]) == 0
    assert (d / "checkpoint" / "latest").read_text() == f"step-{stopped + 20:010d}"


def test_a_dead_worker_stops_the_run_with_a_checkpoint_that_resumes_exactly(tmp_path):
    config = Config(num_envs=2, actors="processes", buffer_size=300, stall_steps=8, train_every=2, target_every=50,
                    network="small",
                    total_steps=160, checkpoint_every=10**6, seed=1)
    assert Trainer(config, tmp_path / "one", progress_bar=False).run().exit_code == 0

    t = Trainer(config, tmp_path / "split", progress_bar=False)
    for _ in range(40):
        t.step()
    t.actors.procs[1].kill()
    t.actors.procs[1].join()
    outcome = t.run()
    assert (outcome.reason, outcome.steps, outcome.exit_code) == ("actor", 80, 1)
    line = report(outcome, tmp_path / "split")  # what train.py tells the user
    assert "environment worker process 1 (exit code -9) died at agent step 80" in line and "--resume" in line
    assert (tmp_path / "split" / "checkpoint" / "latest").read_text() == "step-0000000080"
    assert Trainer(config, tmp_path / "split", resume=True, progress_bar=False).run().exit_code == 0
    assert rows(tmp_path / "one") == rows(tmp_path / "split")
    assert (tmp_path / "one" / "params.msgpack").read_bytes() == (tmp_path / "split" / "params.msgpack").read_bytes()


def test_progress_reads_the_single_environment_layout_of_older_checkpoints():
    from jax_mario.training.state import Episode, Progress

    old = {"steps": 7, "episodes": 1, "updates": 3, "wall": 2.5, "csv_rows": 1, "recent_rewards": [4.0],
           "recent_wins": [0], "actions": [1, 3], "reward": 6.0, "max_x": 60, "metrics": [[0.5, 1.0, 0.2]],
           "episode_wall": 1.5}
    p = Progress.from_dict(old)
    assert p.envs == [Episode(actions=[1, 3], reward=6.0, max_x=60, metrics=[[0.5, 1.0, 0.2]], wall=1.5)]
    assert (p.steps, p.updates, p.recent_rewards) == (7, 3, [4.0])
    assert Progress.from_dict(dataclasses.asdict(p)) == p


def test_the_last_checkpoint_is_written_once_when_the_interval_divides_the_budget(tmp_path):
    class Counting(Trainer):
        def save(self):
            super().save()
            saves.append(self.p.steps)

    saves = []
    config = Config(env="corridor", buffer_size=300, learning_starts=10**6, total_steps=200, checkpoint_every=100,
                    network="small")
    assert Counting(config, tmp_path / "even", progress_bar=False).run().exit_code == 0
    assert saves == [100, 200]
    saves.clear()
    assert Counting(config.replace(total_steps=250), tmp_path / "odd", progress_bar=False).run().exit_code == 0
    assert saves == [100, 200, 250]
