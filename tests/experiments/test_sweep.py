"""bin/sweep.py: a grid of runs on a local Ray (2 CPUs), fault tolerance, and the grid's bookkeeping."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from runs import ROOT, rows, untimed

from jax_mario.cli.sweep import main as sweep_main
from jax_mario.cli.train import train_main
from jax_mario.experiments import grid
from jax_mario.experiments.grid import SweepError
from jax_mario.experiments.sweep import check_resources
from jax_mario.storage import rundir
from jax_mario.storage.files import FileError

FLAGS = ["--env", "corridor", "--buffer-size", "300", "--stall-steps", "8", "--train-every", "2",
         "--target-every", "50", "--checkpoint-every", "100"]  # the paper's CNN: a trial lasts long enough to be killed
ENV = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
TOTAL = 300  # agent steps of every trial: three checkpoints, so a kill can fall between two


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """bin/train.py runs of the same settings as the sweeps' trials, trained once each."""
    made = {}

    def get(variant: str, seed: int, total: int) -> Path:
        key = (variant, seed, total)
        if key not in made:
            d = tmp_path_factory.mktemp("ref") / f"{variant}-seed{seed}"
            assert train_main([*FLAGS, "--variant", variant, "--seed", str(seed), "--total-steps", str(total),
                               "--run-dir", str(d), "--no-progress"]) == 0
            made[key] = d
        return made[key]

    return get


def sweep_cmd(exp_dir, *flags) -> list[str]:
    return [sys.executable, str(ROOT / "bin" / "sweep.py"), str(exp_dir), *FLAGS, "--report-every", "1", *flags]


def wait_for(predicate, timeout=1200.0, what="the condition", proc=None):
    """Poll ``predicate``; fail at once if ``proc`` (the sweep's driver) has exited. The timeout
    is a hang guard, not a speed bound: beside a training run on 2 cores, 240 s was once too short."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the sweep exited (rc {proc.returncode}) before {what}: {proc.stderr.read()[-2000:]}")
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def checkpointed(run_dir: Path) -> bool:
    """A checkpoint with steps still to go: a kill now leaves the trial unfinished."""
    try:
        meta = rundir.checkpoint_meta(run_dir)
    except FileError:  # caught between writes
        return False
    return meta is not None and meta["step"] <= TOTAL - 200


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def trials_named(exp: Path, names: list[str]) -> list:
    flags = {"env": "corridor", "buffer_size": 300, "stall_steps": 8, "train_every": 2, "target_every": 50,
             "checkpoint_every": 100, "total_steps": TOTAL}
    return [t for t in grid.make_grid(exp, ["dqn", "ddqn"], [0, 1], flags, None) if t.name in names]


def same_run(a: Path, b: Path) -> bool:
    return (a / "params.msgpack").read_bytes() == (b / "params.msgpack").read_bytes() and \
        untimed(rows(a)) == untimed(rows(b))


def test_a_grid_killed_and_run_again_gives_the_runs_train_py_gives(tmp_path, reference):
    """2 variants x 2 seeds; the driver is killed with one trial done and one under way; the
    same command again finishes the grid without rerunning the finished trial, and every run
    is bit-identical to a bin/train.py run of its settings."""
    exp = tmp_path / "exp"
    cmd = sweep_cmd(exp, "--variants", "dqn", "ddqn", "--seeds", "0,1", "--total-steps", str(TOTAL))
    names = [f"{v}-seed{s}" for v in ("dqn", "ddqn") for s in (0, 1)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)

    def one_done_one_under_way():
        states = {n: grid.read_trial(exp / n).get("state") for n in names}
        return "done" in states.values() and any(
            s == "running" and checkpointed(exp / n) for n, s in states.items())

    wait_for(one_done_one_under_way, what="one trial done, one under way", proc=proc)
    done = [n for n in names if grid.read_trial(exp / n).get("state") == "done"]
    under_way = [n for n in names if grid.read_trial(exp / n).get("state") == "running" and checkpointed(exp / n)]
    pids = [grid.read_trial(exp / n)["pid"] for n in under_way]
    proc.kill()
    proc.communicate()
    wait_for(lambda: all(gone(pid) for pid in pids), timeout=300, what="the workers to die with the driver's Ray")
    assert under_way and all(grid.status(t) == "continue" for t in trials_named(exp, under_way))
    mtimes = {n: (exp / n / "params.msgpack").stat().st_mtime_ns for n in done}
    out = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=1800)
    assert out.returncode == 0, out.stderr
    assert "grid: 4 trials: 4 done" in out.stderr
    record = json.loads((exp / "sweep.json").read_text())
    assert record["variants"] == ["dqn", "ddqn"] and record["seeds"] == [0, 1]
    for n in done:  # not rerun
        assert (exp / n / "params.msgpack").stat().st_mtime_ns == mtimes[n] and grid.read_trial(exp / n)["attempt"] == 1
    for n in under_way:
        assert grid.read_trial(exp / n)["attempt"] == 2
    for n in names:
        variant, seed = n.rsplit("-seed", 1)
        assert same_run(exp / n, reference(variant, int(seed), TOTAL)), n


def test_a_killed_worker_is_retried_from_its_checkpoint(tmp_path, reference):
    exp, total = tmp_path / "exp", TOTAL
    run = exp / "ddqn-seed0"
    proc = subprocess.Popen(sweep_cmd(exp, "--seeds", "0", "--total-steps", str(total)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    wait_for(lambda: checkpointed(run) and grid.read_trial(run).get("state") == "running", what="a checkpoint",
             proc=proc)
    pid = grid.read_trial(run)["pid"]
    os.kill(pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=1800)
    assert proc.returncode == 0, err
    trial = grid.read_trial(run)
    assert trial["attempt"] == 2 and trial["pid"] != pid and trial["state"] == "done"
    assert "continue" in (run / "train.log").read_text().splitlines()[-2]  # the retry resumed
    assert same_run(run, reference("ddqn", 0, total))


# -- the grid's bookkeeping and bad input -------------------------------------------------------------

def test_parse_seeds():
    assert grid.parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert grid.parse_seeds("0,2,5") == [0, 2, 5]
    assert grid.parse_seeds("0-2,7") == [0, 1, 2, 7]
    for bad in ("3-1", "-1", "a", "0,,1", "0-2,1"):
        with pytest.raises(SweepError):
            grid.parse_seeds(bad)


def test_grid_configs_follow_the_preset_and_flags(tmp_path):
    trials = grid.make_grid(tmp_path, ["dqn", "ddqn"], [3], {"lr": 1e-4, "n_step": 5}, "flag")
    assert [t.name for t in trials] == ["dqn-seed3", "ddqn-seed3"]
    c = trials[1].config
    assert (c.variant, c.seed, c.lr, c.n_step, c.dueling, c.run_dir) == ("ddqn", 3, 1e-4, 5, True,
                                                                        str(tmp_path / "ddqn-seed3"))


def test_claim_refuses_another_grid_but_a_larger_budget(tmp_path):
    grid.claim(tmp_path, grid.grid_record(["ddqn"], [0], {"total_steps": 100, "lr": 0.001}, None))
    grid.claim(tmp_path, grid.grid_record(["ddqn"], [0], {"total_steps": 900, "lr": 0.001}, None))
    assert json.loads((tmp_path / "sweep.json").read_text())["flags"]["total_steps"] == 900
    with pytest.raises(SweepError, match="holds another sweep.*flags"):
        grid.claim(tmp_path, grid.grid_record(["ddqn"], [0], {"total_steps": 900, "lr": 0.01}, None))
    with pytest.raises(SweepError, match="seeds"):
        grid.claim(tmp_path, grid.grid_record(["ddqn"], [0, 1], {"total_steps": 900, "lr": 0.001}, None))


def test_status_new_continue_done(tmp_path, reference):
    trial = grid.make_grid(tmp_path, ["ddqn"], [0], {"env": "corridor", "buffer_size": 300, "stall_steps": 8,
                                                     "train_every": 2, "target_every": 50, "checkpoint_every": 100,
                                                     "total_steps": 200}, None)[0]
    assert grid.status(trial) == "new"
    ref = reference("ddqn", 0, 200)
    done = trial.__class__(trial.name, trial.config.replace(run_dir=str(ref)), None)
    assert grid.status(done) == "done"
    # The last episode ended before the budget; the progress line still shows all of it.
    assert int(rows(ref)[-1]["agent_steps"]) < 200 and grid.summary(done)["steps"] == 200
    longer = trial.config.replace(run_dir=str(ref), total_steps=400)
    assert grid.status(trial.__class__(trial.name, longer, None)) == "continue"
    other = trial.config.replace(run_dir=str(ref), lr=0.1)
    with pytest.raises(SweepError, match="another config.*lr"):
        grid.status(trial.__class__(trial.name, other, None))


def test_a_trial_continued_to_a_larger_budget_keeps_its_beta_schedule(tmp_path):
    """The stored config, the grid's budget, beta's horizon pinned to the first (Config.continued)."""
    trial = grid.make_grid(tmp_path, ["ddqn"], [0], {"env": "corridor", "priority": "proportional",
                                                     "total_steps": 200}, None)[0]
    Path(trial.config.run_dir).mkdir()
    rundir.write_config(Path(trial.config.run_dir), trial.config)
    more = grid.resumed_config(trial.__class__(trial.name, trial.config.replace(total_steps=400), None))
    assert (more.total_steps, more.priority_beta_steps, more.run_dir) == (400, 200, trial.config.run_dir)


def test_resources_the_cluster_lacks_fail_at_once():
    nodes = [{"Alive": True, "Resources": {"CPU": 2.0}}, {"Alive": False, "Resources": {"CPU": 64.0, "GPU": 8.0}}]
    check_resources(nodes, 2, 0)
    with pytest.raises(SweepError, match="asks for 1 CPUs and 1 GPUs.*largest node.*2 CPUs and 0 GPUs"):
        check_resources(nodes, 1, 1)
    with pytest.raises(SweepError, match="3 CPUs"):
        check_resources(nodes, 3, 0)


@pytest.mark.parametrize("flags", [
    ["--variants", "dqn", "sarsa"],
    ["--seeds", "3-1"],
    ["--seed", "1"],
    ["--run-dir", "x"],
    ["--lr", "-1"],
    ["--preset", "nope"],
    ["--max-concurrent", "0"],
    ["--cpus-per-trial", "0"],
])
def test_bad_flags_exit_2(tmp_path, capsys, flags):
    with pytest.raises(SystemExit) as e:
        sweep_main([str(tmp_path / "exp"), *flags])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error:" in err
    assert not (tmp_path / "exp").exists()  # nothing written


def test_a_gpu_this_machine_lacks_exits_2_at_once(tmp_path):
    out = subprocess.run(sweep_cmd(tmp_path / "exp", "--gpus-per-trial", "1", "--total-steps", "10"),
                         capture_output=True, text=True, env=ENV, timeout=120)
    assert out.returncode == 2
    assert "asks for 1 CPUs and 1 GPUs" in out.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("address, message", [
    ("FREE", "no Ray cluster answers at 127.0.0.1:{port}"),
    ("localhost", "invalid --address 'localhost': give HOST:PORT"),
    ("host:port", "invalid --address 'host:port': give HOST:PORT"),
])
def test_an_address_without_a_cluster_is_one_line_at_once(tmp_path, capsys, address, message):
    import socket

    with socket.socket() as s:  # a port nothing listens on once closed
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"127.0.0.1:{port}" if address == "FREE" else address
    start = time.perf_counter()
    code = sweep_main([str(tmp_path / "exp"), "--variants", "ddqn", "--seeds", "0", "--address", address])
    assert code == 2 and time.perf_counter() - start < 30  # Ray alone retries for minutes
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.format(port=port) in err
    assert not (tmp_path / "exp").exists()  # nothing written
