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


def test_a_killed_worker_is_retried_and_a_killed_grid_is_finished_by_the_same_command(tmp_path, reference):
    """2 variants, one trial at a time (`--max-concurrent 1`). The first trial's worker is killed
    after a checkpoint: Ray retries it from there. The driver is killed once that trial is done
    and the second is under way: the same command again finishes the grid without rerunning the
    finished trial. Both runs are bit-identical to bin/train.py runs of their settings."""
    exp = tmp_path / "exp"
    cmd = sweep_cmd(exp, "--variants", "dqn", "ddqn", "--seeds", "0", "--max-concurrent", "1",
                    "--total-steps", str(TOTAL))
    first, second = exp / "dqn-seed0", exp / "ddqn-seed0"
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)

    def under_way(run):
        return grid.read_trial(run).get("state") == "running" and checkpointed(run)

    wait_for(lambda: under_way(first), what="the first trial's checkpoint", proc=proc)
    killed = grid.read_trial(first)["pid"]
    os.kill(killed, signal.SIGKILL)
    wait_for(lambda: grid.read_trial(first).get("state") == "done" and under_way(second),
             what="the first trial done, the second under way", proc=proc)
    worker = grid.read_trial(second)["pid"]
    proc.kill()
    proc.communicate()
    wait_for(lambda: gone(worker), timeout=300, what="the worker to die with the driver's Ray")
    retried = grid.read_trial(first)
    assert retried["attempt"] == 2 and retried["pid"] != killed
    assert "continue" in (first / "train.log").read_text().splitlines()[-2]  # the retry resumed
    assert grid.status(trials_named(exp, [second.name])[0]) == "continue"
    mtime = (first / "params.msgpack").stat().st_mtime_ns

    out = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=1800)
    assert out.returncode == 0, out.stderr
    assert "grid: 2 trials: 2 done" in out.stderr
    record = json.loads((exp / "sweep.json").read_text())
    assert record["variants"] == ["dqn", "ddqn"] and record["seeds"] == [0]
    # the finished trial is not rerun; the one under way continued from its checkpoint
    assert (first / "params.msgpack").stat().st_mtime_ns == mtime and grid.read_trial(first)["attempt"] == 2
    assert grid.read_trial(second)["attempt"] == 2
    assert same_run(first, reference("dqn", 0, TOTAL)) and same_run(second, reference("ddqn", 0, TOTAL))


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


def test_status_new_continue_done(tmp_path):
    trial = grid.make_grid(tmp_path, ["ddqn"], [0], {"env": "corridor", "buffer_size": 300, "stall_steps": 8,
                                                     "train_every": 2, "target_every": 50, "checkpoint_every": 100,
                                                     "network": "small", "total_steps": 200}, None)[0]
    assert grid.status(trial) == "new"
    ref = tmp_path / "ref"  # bin/train.py's run of the trial's settings
    assert train_main([*FLAGS, "--network", "small", "--variant", "ddqn", "--seed", "0", "--total-steps", "200",
                       "--run-dir", str(ref), "--no-progress"]) == 0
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
