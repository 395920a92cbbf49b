"""Helpers of the tests that train through the command line: small settings and the CSV."""

import csv
from pathlib import Path

from jax_mario.cli import train_main

ROOT = Path(__file__).resolve().parents[1]
# Small and quick: a 300-transition buffer, episodes cut after 8 steps without progress.
SMALL = ["--buffer-size", "300", "--stall-steps", "8", "--train-every", "2", "--target-every", "50",
         "--no-progress", "--seed", "1"]
TIMING_COLUMNS = {"wall_seconds", "steps_per_s"}


def train(run_dir, *flags, small=SMALL) -> int:
    return train_main([*small, "--run-dir", str(run_dir), *flags])


def rows(run_dir) -> list[dict]:
    with open(Path(run_dir) / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f))


def untimed(episodes: list[dict]) -> list[dict]:
    """The rows without their wall-clock columns, which no two runs share."""
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in episodes]
