"""The demonstration's levers through the training program: resume, bookkeeping, bad flags."""

import csv

import pytest
from runs import corridor, untimed

from jax_mario.cli.train import train_main

CORRIDOR = corridor(2)
DEMO = ["--demo", "search", "--restarts", "backward", "--restart-prob", "0.6", "--backward-first", "1",
        "--backward-stride", "1", "--backward-window", "2", "--demo-pretrain", "10", "--priority", "proportional",
        "--priority-beta-steps", "1000", "--eval-every", "40"]  # beta on a clock of its own: the budgets differ


def rows(run_dir, name="episodes.csv"):
    with open(run_dir / name, newline="") as f:
        return list(csv.DictReader(f))


def test_a_resumed_demo_run_equals_one_that_never_stopped(tmp_path):
    one, split = tmp_path / "one", tmp_path / "split"
    assert train_main([*CORRIDOR, *DEMO, "--run-dir", str(one), "--total-steps", "240"]) == 0
    assert train_main([*CORRIDOR, *DEMO, "--run-dir", str(split), "--total-steps", "120"]) == 0
    assert train_main(["--resume", str(split), "--total-steps", "240", "--no-progress"]) == 0
    assert untimed(rows(one)) == untimed(rows(split))
    timeless = lambda r: {k: v for k, v in r.items() if k not in ("wall_seconds", "eval_seconds")}  # noqa: E731
    assert [timeless(r) for r in rows(one, "evaluations.csv")] == [timeless(r) for r in rows(split, "evaluations.csv")]
    assert (one / "params.msgpack").read_bytes() == (split / "params.msgpack").read_bytes()
    # Episodes from the demonstration are restarted ones: never wins, and some there were.
    episodes = rows(one)
    assert any(r["restarted"] == "1" for r in episodes) and any(r["restarted"] == "0" for r in episodes)
    assert all(int(r["start_x_pos"]) > 1 for r in episodes if r["restarted"] == "1")


@pytest.mark.parametrize("argv, message", [
    (["--restarts", "backward"], "--restarts: backward starts from a demonstration: give --demo search too"),
    (["--demo", "replay"], "--demo"),
    (["--demo", "search", "--demo-share", "1"], "--demo-share: must be in [0, 1)"),
    (["--demo", "search", "--demo-margin", "-0.1"], "--demo-margin: must be >= 0"),
    (["--demo", "search", "--demo-pretrain", "-1"], "--demo-pretrain: must be >= 0"),
    (["--demo", "search", "--backward-rate", "0"], "--backward-rate: must be in (0, 1]"),
    (["--demo", "search", "--backward-stride", "0"], "--backward-stride: must be >= 1"),
    (["--demo", "search", "--backward-spread", "1.5"], "--backward-spread: must be in [0, 1]"),
])
def test_bad_demo_flags_exit_2_naming_the_valid_choices(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_main([*argv, "--env", "corridor", "--run-dir", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and message in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()
