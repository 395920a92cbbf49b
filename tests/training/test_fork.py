"""``bin/train.py --fork RUN_DIR --run-dir NEW``: a new run from another's checkpoint, some training settings
changed, the source untouched (jax_mario.storage.fork)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from runs import refused, rows, untimed

from jax_mario.cli.train import train_main
from jax_mario.storage.fork import FORKABLE, fork_differences, fork_run

# The corridor (no emulator) with two environments and sticky training possible at the step.
FLAGS = ["--env", "corridor", "--buffer-size", "300", "--train-every", "2", "--target-every", "50",
         "--learning-starts", "32", "--network", "small", "--no-progress", "--seed", "1", "--num-envs", "2"]


def digests(run_dir: Path) -> dict:
    return {str(p.relative_to(run_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run_dir.rglob("*")) if p.is_file()}


@pytest.fixture
def source(tmp_path) -> Path:
    run = tmp_path / "source"
    assert train_main([*FLAGS, "--run-dir", str(run), "--total-steps", "120"]) == 0
    return run


def test_a_fork_without_changes_goes_on_as_the_resume_would_and_leaves_its_source(source, tmp_path):
    before = digests(source)
    assert train_main(["--fork", str(source), "--run-dir", str(tmp_path / "fork"), "--total-steps", "240",
                       "--no-progress"]) == 0
    assert digests(source) == before  # hard-linked chunks and snapshots, copied logs: nothing written back
    assert train_main(["--resume", str(source), "--total-steps", "240", "--no-progress"]) == 0
    assert untimed(rows(tmp_path / "fork")) == untimed(rows(source))
    assert (tmp_path / "fork" / "params.msgpack").read_bytes() == (source / "params.msgpack").read_bytes()


def test_the_checkpoint_is_linked_and_the_logs_copied(source, tmp_path):
    fork_run(source, tmp_path / "fork", {"target_epsilon": 0.05})
    for name in ("checkpoint/chunks", "checkpoint/" + (source / "checkpoint" / "latest").read_text().strip()):
        for f in (source / name).iterdir():
            assert (tmp_path / "fork" / name / f.name).stat().st_ino == f.stat().st_ino  # one file on disk
    for name in ("episodes.csv", "params.msgpack"):
        copy = tmp_path / "fork" / name
        assert copy.read_bytes() == (source / name).read_bytes()
        assert copy.stat().st_ino != (source / name).stat().st_ino  # appended to by the fork: its own
    assert json.loads((tmp_path / "fork" / "config.json").read_text())["config"]["target_epsilon"] == 0.05


def test_a_fork_records_its_source_and_trains_under_its_changes(source, tmp_path):
    fork = tmp_path / "fork"
    assert train_main(["--fork", str(source), "--run-dir", str(fork), "--total-steps", "240",
                       "--train-sticky", "0.9", "--no-progress"]) == 0
    record = json.loads((fork / "config.json").read_text())
    assert record["forked_from"]["run_dir"] == str(source) and record["forked_from"]["agent_steps"] == 120
    assert record["forked_from"]["changed"] == {"total_steps": [120, 240], "train_sticky": [0.0, 0.9]}
    assert record["config"]["run_dir"] == str(fork) and record["config"]["train_sticky"] == 0.9
    assert fork_differences(fork) == ["total_steps", "train_sticky"] and fork_differences(source) == []
    assert train_main(["--resume", str(source), "--total-steps", "240", "--no-progress"]) == 0
    # The episodes that ended before the fork are the source's; after it, the repeated actions change them.
    cut = sum(1 for r in rows(fork) if int(r["agent_steps"]) <= 120)
    assert cut > 0
    assert untimed(rows(fork))[:cut] == untimed(rows(source))[:cut]
    assert untimed(rows(fork)) != untimed(rows(source))


def test_a_forked_run_resumes_as_one_that_never_stopped(source, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert train_main(["--fork", str(source), "--run-dir", str(a), "--total-steps", "240", "--train-sticky",
                       "0.5", "--no-progress"]) == 0
    assert train_main(["--fork", str(source), "--run-dir", str(b), "--total-steps", "180", "--train-sticky",
                       "0.5", "--no-progress"]) == 0
    assert train_main(["--resume", str(b), "--total-steps", "240", "--no-progress"]) == 0
    assert untimed(rows(a)) == untimed(rows(b))
    assert (a / "params.msgpack").read_bytes() == (b / "params.msgpack").read_bytes()


@pytest.mark.parametrize("extra, message", [
    (["--network", "nature"], "not --network"),
    (["--buffer-size", "600"], "not --buffer-size"),
    (["--resume", "X"], "cannot be given with --resume"),
    (["--preset", "flag"], "cannot be given with --resume or --preset"),
])
def test_a_fork_refuses_what_it_cannot_change_in_one_line(source, tmp_path, capsys, extra, message):
    before = digests(source)
    err = refused(["--fork", str(source), "--run-dir", str(tmp_path / "fork"), *extra], capsys)
    assert message in err
    if "not --" in message:
        assert "valid: " in err and "--train-sticky" in err and "--total-steps" in err
    assert not (tmp_path / "fork").exists() and digests(source) == before


def test_a_fork_needs_a_new_run_dir(source, tmp_path, capsys):
    assert "--fork needs --run-dir NEW" in refused(["--fork", str(source)], capsys)
    assert "already exists" in refused(["--fork", str(source), "--run-dir", str(source)], capsys)


def test_a_source_without_a_checkpoint_is_one_line_and_writes_nothing(source, tmp_path, capsys):
    bare = tmp_path / "bare"  # a run's config.json, no checkpoint yet
    bare.mkdir()
    (bare / "config.json").write_bytes((source / "config.json").read_bytes())
    for run, message in [(bare, "no checkpoint to fork from"), (tmp_path / "none", "no such file")]:
        assert train_main(["--fork", str(run), "--run-dir", str(tmp_path / "fork"), "--no-progress"]) == 1
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err
        assert not (tmp_path / "fork").exists() and not (tmp_path / "fork.forking").exists()


def test_the_forkable_settings_are_config_fields_that_keep_every_array():
    from jax_mario.config import Config

    fields = set(Config.__dataclass_fields__)
    assert FORKABLE <= fields
    for shape_or_archive in ("buffer_size", "network", "dueling", "num_envs", "n_step", "replay", "priority",
                             "restarts", "seed", "world", "stage", "actions", "frame_stack", "variant"):
        assert shape_or_archive not in FORKABLE
