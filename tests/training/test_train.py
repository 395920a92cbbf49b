"""The training program on the real emulator: run directory, export, exact resume, faults."""

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as iio
import jax
import numpy as np
import pytest
from PIL import Image, ImageSequence
from runs import ROOT, SMALL, rows, train, untimed

from jax_mario.analysis.curves import trailing_mean
from jax_mario.cli.evaluate import evaluate_main
from jax_mario.cli.plot import plot_main
from jax_mario.cli.train import train_main
from jax_mario.learner.networks import FEATURES, q_network
from jax_mario.learner.updates import create_state
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.replay.frames import FrameReplayBuffer
from jax_mario.storage.checkpoint import load_checkpoint, load_params
from jax_mario.storage.files import FileError
from jax_mario.storage.rundir import CSV_COLUMNS


def learner_and_replay(run_dir, variant="ddqn", buffer=300, replay="stacks"):
    state = create_state(jax.random.key(0), 5, variant=variant, target_every=50, features=FEATURES["small"])
    replay = (FrameReplayBuffer if replay == "frames" else ReplayBuffer)(buffer, (4, 84, 84), 0)
    return load_checkpoint(run_dir, state, replay), replay


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One real run of 200 agent steps for each variant."""
    out = {}
    for variant in ("dqn", "dqn-target", "ddqn"):
        d = tmp_path_factory.mktemp("runs") / variant
        assert train(d, "--variant", variant, "--total-steps", "200", "--checkpoint-every", "100") == 0
        out[variant] = d
    return out


@pytest.mark.parametrize("variant", ["dqn", "dqn-target", "ddqn"])
def test_a_run_writes_every_file(runs, variant):
    d = runs[variant]
    record = json.loads((d / "config.json").read_text())
    assert record["config"]["variant"] == variant and record["config"]["buffer_size"] == 300
    assert record["versions"]["nes-py"] == "9.0.1" and record["versions"]["gym-super-mario-bros"] == "9.1.0"
    assert record["device"].startswith("cpu") and "git_commit" in record

    episodes = rows(d)
    assert list(episodes[0]) == list(CSV_COLUMNS) and len(episodes) >= 2
    steps = [int(r["agent_steps"]) for r in episodes]
    assert steps == sorted(steps) and steps[-1] <= 200
    assert sum(int(r["length"]) for r in episodes) == steps[-1]
    assert all(np.isfinite(float(r["mean_loss"])) for r in episodes[1:])  # learning began in episode 1 or 2

    events = list((d / "tb").glob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 100

    assert (d / "checkpoint" / "latest").read_text() == "step-0000000200"
    loaded, replay = learner_and_replay(d, variant)
    assert loaded["step"] == 200 and len(replay) == 200
    assert loaded["progress"]["steps"] == 200 and int(loaded["learner"].step) == loaded["progress"]["updates"] > 0

    # The export loads back into the network and reproduces the trained Q-values.
    params = load_params(d / "params.msgpack")
    obs = replay.obs[:8]
    net = q_network(5, False, FEATURES["small"])  # the runs train the small network (runs.SMALL)
    np.testing.assert_array_equal(net.apply(params, obs), net.apply(loaded["learner"].params, obs))


@pytest.mark.parametrize("replay", ["stacks", "frames"])
def test_resume_equals_one_go(tmp_path, replay):
    one, split = tmp_path / "one", tmp_path / "split"
    # 2-step returns: the checkpoint must also carry the n-step window of the episode under way.
    flags = ("--checkpoint-every", "1000", "--n-step", "2", "--replay", replay)
    assert train(one, "--total-steps", "240", *flags) == 0
    assert train(split, "--total-steps", "120", *flags) == 0
    mid, _ = learner_and_replay(split, replay=replay)
    assert mid["progress"]["envs"][0]["actions"], "the checkpoint should fall inside an episode"
    assert train_main(["--resume", str(split), "--total-steps", "240", "--no-progress"]) == 0

    a, b = untimed(rows(one)), untimed(rows(split))
    assert len(a) == len(b) >= 2
    for ra, rb in zip(a, b):
        assert ra == rb
    assert (one / "params.msgpack").read_bytes() == (split / "params.msgpack").read_bytes()
    la, _ = learner_and_replay(one, replay=replay)
    lb, _ = learner_and_replay(split, replay=replay)
    leaves_a, leaves_b = jax.tree.leaves(la["learner"]), jax.tree.leaves(lb["learner"])
    assert len(leaves_a) == len(leaves_b) > 20
    assert all(np.array_equal(x, y) for x, y in zip(leaves_a, leaves_b))  # target params and Adam moments too


def test_sigint_stops_with_a_checkpoint(tmp_path):
    d = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "bin" / "train.py"), *SMALL, "--run-dir", str(d), "--total-steps", "100000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not ((d / "episodes.csv").exists() and len(rows(d)) >= 1):
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert f"--resume {d}" in err
    loaded, _ = learner_and_replay(d)
    assert 0 < loaded["step"] < 100000


def test_nonfinite_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, capsys):
    # Adam moves every weight by about lr per update: lr 1e38 overflows the Q-values at once.
    d = tmp_path / "run"
    assert train(d, "--lr", "1e38", "--total-steps", "400", "--checkpoint-every", "20") == 1
    assert "NaN or infinite" in capsys.readouterr().err
    assert (d / "checkpoint" / "latest").read_text() == "step-0000000020"
    loaded, _ = learner_and_replay(d)
    assert loaded["progress"]["updates"] == 0


def snapshot(d):
    return {p: p.read_bytes() for p in sorted(Path(d).rglob("*")) if p.is_file()}


@pytest.mark.parametrize("damage, message", [
    ("truncate", "learner.msgpack: not a msgpack file, or truncated"),
    ("garbage", "learner.msgpack: not a msgpack file, or truncated"),
    ("actions", r"Dense_1/bias has shape \(5,\), but .* needs \(7,\) \(another action count"),  # small CNN
    ("latest", "no checkpoint found"),
    ("replay", r"checkpoint/chunks/replay_obs-000000-[0-9a-f]{32}\.npy: truncated or damaged: 1000 bytes"),
])
def test_bad_checkpoints_are_refused_and_nothing_is_overwritten(runs, tmp_path, capsys, damage, message):
    d = tmp_path / "run"
    shutil.copytree(runs["ddqn"], d)
    folder = d / "checkpoint" / "step-0000000200"
    if damage == "truncate":
        data = (folder / "learner.msgpack").read_bytes()
        (folder / "learner.msgpack").write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        (folder / "learner.msgpack").write_bytes(b"not msgpack at all")
    elif damage == "actions":
        record = json.loads((d / "config.json").read_text())
        record["config"]["actions"] = "simple"  # 7 actions against a 5-action checkpoint
        (d / "config.json").write_text(json.dumps(record))
    elif damage == "latest":
        (d / "checkpoint" / "latest").unlink()
    elif damage == "replay":
        chunk = d / "checkpoint" / "chunks" / json.loads((folder / "manifest.json").read_text())[
            "arrays"]["replay_obs"]["chunks"][0]["file"]
        chunk.write_bytes(chunk.read_bytes()[:1000])
    before = snapshot(d)
    assert train_main(["--resume", str(d), "--total-steps", "400", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("error: ") and re.search(message, err), err
    assert snapshot(d) == before


def test_bad_params_files(runs, tmp_path):
    good = runs["ddqn"] / "params.msgpack"
    (tmp_path / "half.msgpack").write_bytes(good.read_bytes()[:5000])
    (tmp_path / "text.msgpack").write_text("hello")
    with pytest.raises(FileError, match="half.msgpack: not a msgpack file, or truncated"):
        load_params(tmp_path / "half.msgpack")
    with pytest.raises(FileError, match="text.msgpack"):
        load_params(tmp_path / "text.msgpack")
    with pytest.raises(FileError, match="params are for 5 actions, but the action set has 7"):
        load_params(good, 7)
    with pytest.raises(FileError, match="no such file"):
        load_params(tmp_path / "missing.msgpack")
    assert evaluate_main([str(tmp_path / "half.msgpack")]) == 1


@pytest.mark.parametrize("argv", [
    ["--world", "9"], ["--variant", "double"], ["--lr", "-1"], ["--batch-size", "0"],
    ["--gamma", "1.5"], ["--buffer-size", "16"], ["--total-steps", "ten"], ["--num-envs", "0"],
    ["--actors", "fibers"], ["--loop", "parallel"],
])
def test_invalid_flags_exit_2(argv, tmp_path):
    with pytest.raises(SystemExit) as e:
        train_main([*argv, "--run-dir", str(tmp_path / "x")])
    assert e.value.code == 2
    assert not (tmp_path / "x").exists()


def test_resume_takes_only_budget_flags(runs):
    with pytest.raises(SystemExit) as e:
        train_main(["--resume", str(runs["ddqn"]), "--lr", "0.1"])
    assert e.value.code == 2


def test_evaluate_records_a_gif(runs, tmp_path, capsys):
    gif = tmp_path / "agent.gif"
    assert evaluate_main([str(runs["ddqn"]), "--episodes", "1", "--epsilon", "0.02", "--stall-steps", "20",
                          "--record", str(gif), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    frames = iio.imread(gif)
    assert frames.shape[1:3] == (240, 256) and len(frames) > 5  # full resolution
    # Every third emulator frame, 50 ms each: real time. (Pillow merges repeated frames, adding
    # up their durations, so the total duration is what to count.)
    with Image.open(gif) as im:
        total_ms = sum(f.info["duration"] for f in ImageSequence.Iterator(im))
    emulator_frames = result["per_episode"][0]["length"] * 4 + 1
    assert total_ms == pytest.approx(emulator_frames / 3 * 50, abs=100)
    assert result["episodes"] == 1 and 0 < result["mean_max_x_pos"] < 3300


def test_saved_evaluations_are_kept_by_epsilon_and_scored_by_compare(runs, tmp_path, capsys):
    from jax_mario.cli.compare import main as compare_main

    run = tmp_path / "dqn-seed1"
    shutil.copytree(runs["dqn"], run)
    printed = {}
    for epsilon, episodes in (("0.02", "2"), ("0", "1"), ("0.02", "3")):  # the second 0.02 replaces the first
        assert evaluate_main([str(run), "--episodes", episodes, "--epsilon", epsilon, "--json", "--save"]) == 0
        printed[epsilon] = json.loads(capsys.readouterr().out)
    saved = json.loads((run / "evaluate.json").read_text())
    assert saved == {"epsilon 0.02": printed["0.02"], "epsilon 0": printed["0"]}
    assert saved["epsilon 0.02"]["episodes"] == 3 and saved["epsilon 0"]["stall_steps"] == 8
    assert compare_main([str(run), "--metric", "eval_max_x", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["epsilon"] == 0.02
    assert report["groups"]["dqn"]["scores"] == [printed["0.02"]["mean_max_x_pos"]]


@pytest.mark.parametrize("argv", [["--random", "--save"], ["PARAMS", "--save"], ["RUN", "--save", "--world", "2"]])
def test_save_needs_a_run_directory_and_its_level(runs, argv, capsys):
    argv = [str(runs["dqn"]) if a == "RUN" else str(runs["dqn"] / "params.msgpack") if a == "PARAMS" else a
            for a in argv]
    with pytest.raises(SystemExit) as e:
        evaluate_main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "--save" in err
    assert not (runs["dqn"] / "evaluate.json").exists()


def test_random_policy_evaluation(capsys):
    assert evaluate_main(["--random", "--episodes", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["policy"] == "random" and len(result["per_episode"]) == 2
    assert result["mean_max_x_pos"] > 40  # it moved


def test_plot_writes_figure_1(runs, tmp_path):
    png = tmp_path / "figure1.png"
    assert plot_main([str(runs["dqn"]), str(runs["ddqn"]), "-o", str(png), "--window", "2"]) == 0
    image = iio.imread(png)
    assert image.ndim == 3 and image.shape[1] > 1000 and image.std() > 5


def test_trailing_mean():
    np.testing.assert_allclose(trailing_mean([2, 4, 6, 8], 2), [2, 3, 5, 7])
    np.testing.assert_allclose(trailing_mean([1, 0, 0, 1], 10), [1, 0.5, 1 / 3, 0.5])


def test_a_full_disk_stops_with_one_line_and_a_later_resume_works(tmp_path):
    """A file-size limit in the child (RLIMIT_FSIZE; Python ignores SIGXFSZ, so writes fail with
    EFBIG) stands in for a full disk: the checkpoint fails, the previous one stays."""
    flags = ["--env", "corridor", "--buffer-size", "300", "--stall-steps", "8", "--checkpoint-every", "100",
             "--train-every", "4", "--network", "small", "--no-progress", "--seed", "1"]
    d, ref = tmp_path / "run", tmp_path / "ref"
    assert train_main([*flags, "--run-dir", str(d), "--total-steps", "100"]) == 0
    limited = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20)); "
               "from jax_mario.cli.train import train_main; sys.exit(train_main(sys.argv[1:]))")
    out = subprocess.run([sys.executable, "-c", limited, "--resume", str(d), "--total-steps", "300", "--no-progress"],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 1, out.stderr[-2000:]
    errors = [line for line in out.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert "cannot write" in errors[0] and "needed" in errors[0] and "--resume" in errors[0]
    assert not list((d / "checkpoint").glob("*.tmp")) and not list((d / "checkpoint" / "chunks").glob("*.tmp"))
    assert (d / "checkpoint" / "latest").read_text().strip() == "step-0000000100"
    # Space again: the resume goes on from step 100 and ends as a run that never stopped.
    assert train_main(["--resume", str(d), "--total-steps", "300", "--no-progress"]) == 0
    assert train_main([*flags, "--run-dir", str(ref), "--total-steps", "300"]) == 0
    assert (d / "params.msgpack").read_bytes() == (ref / "params.msgpack").read_bytes()
    assert untimed(rows(d)) == untimed(rows(ref))


def test_a_run_killed_before_its_first_checkpoint_starts_again_on_resume(tmp_path, capsys):
    d = tmp_path / "killed"
    cmd = [sys.executable, str(ROOT / "bin" / "train.py"), *SMALL, "--run-dir", str(d), "--total-steps", "100000",
           "--checkpoint-every", "100000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None and not (
            (d / "episodes.csv").exists() and len(rows(d)) >= 2):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)  # as a power cut: no checkpoint of its own
    proc.wait()
    assert len(rows(d)) >= 2 and not (d / "checkpoint" / "latest").exists()
    assert train_main(["--resume", str(d), "--total-steps", "60", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"{d}: no checkpoint yet (the run stopped before its first, due every 100,000 agent steps): " \
           "starting it again from its start" in err
    # From its start: the same episodes and params as the same run trained to 60 steps in one go.
    assert train(tmp_path / "one", "--total-steps", "60", "--checkpoint-every", "100000") == 0
    assert untimed(rows(d)) == untimed(rows(tmp_path / "one"))
    assert (d / "params.msgpack").read_bytes() == (tmp_path / "one" / "params.msgpack").read_bytes()
    assert len(list((d / "tb").iterdir())) == 1  # the killed run's TensorBoard events went with it
