"""Helpers of the tests that train through the command line: small settings and the CSV."""

import csv
from pathlib import Path

import pytest

from jax_mario.cli.train import train_main

ROOT = Path(__file__).resolve().parents[1]
# Small and quick: a 300-transition buffer, episodes cut after 8 steps without progress, and the small
# Q-network (a few filters): these runs check bookkeeping (resume, logs, refusals), not learning, which
# tests/training/test_learning.py checks (with the small network, and once with the paper's CNN).
SMALL = ["--buffer-size", "300", "--stall-steps", "8", "--train-every", "2", "--target-every", "50",
         "--network", "small", "--no-progress", "--seed", "1"]
TIMING_COLUMNS = {"wall_seconds", "steps_per_s"}


def corridor(seed: int, *flags: str) -> list[str]:
    """train.py flags of a corridor run with the small Q-network: it still learns to walk right
    within a few hundred agent steps (at seed 1 its first greedy clear comes at 350), in seconds."""
    return ["--env", "corridor", "--buffer-size", "300", "--train-every", "2", "--target-every", "50",
            "--learning-starts", "32", "--network", "small", "--no-progress", "--seed", str(seed), *flags]


def train(run_dir, *flags, small=SMALL) -> int:
    return train_main([*small, "--run-dir", str(run_dir), *flags])


def rows(run_dir) -> list[dict]:
    with open(Path(run_dir) / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


def untimed(episodes: list[dict]) -> list[dict]:
    """The rows without their wall-clock columns, which no two runs share."""
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in episodes]


def resumed_equals_one_go(tmp_path, flags, total: int = 400) -> list[dict]:
    """Train ``total`` agent steps in one go into tmp_path/one, and half, then a resume to
    ``total``, into tmp_path/split; assert both give the same episodes and params; the rows."""
    assert train(tmp_path / "one", *flags, "--total-steps", str(total)) == 0
    assert train(tmp_path / "split", *flags, "--total-steps", str(total // 2)) == 0
    assert train_main(["--resume", str(tmp_path / "split"), "--total-steps", str(total), "--no-progress"]) == 0
    one = rows(tmp_path / "one")
    assert untimed(one) == untimed(rows(tmp_path / "split"))
    assert (tmp_path / "one" / "params.msgpack").read_bytes() == (tmp_path / "split" / "params.msgpack").read_bytes()
    return one


def refused(flags: list[str], capsys) -> str:
    """train.py's one-line refusal of ``flags``: assert it exits 2 with one line; that line."""
    with pytest.raises(SystemExit) as e:
        train_main(flags)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    return err
