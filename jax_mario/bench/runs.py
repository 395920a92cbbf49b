"""The learning benchmark's run directories: one per seed, started, continued or left as done.

A long benchmark spans sessions: ``bench.py learn`` run again with the same flags finds
each seed's run directory, continues a run whose checkpoint is short of the budget (the
Trainer's exact resume) and skips the training of one that is done. A directory holding
a run of another config is an error: its numbers would not be this command's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from jax_mario.config import Config, config_differences
from jax_mario.storage import rundir
from jax_mario.storage.files import FileError

# Not part of what a run is: where it lives, and its budget, which a resume may raise (as train.py --resume).
IGNORED = ("run_dir", "total_steps")


class LearnError(Exception):
    """The benchmark cannot go on (a run directory of another config, training that failed); one line."""


@dataclass(frozen=True)
class SeedRun:
    """One seed's run: where, with which config, and what this call does with it."""

    seed: int
    run_dir: Path
    config: Config
    status: str  # "new": train from scratch; "continue": resume to the budget; "done": training is skipped
    steps: int  # agent steps trained before this call


def parse_seeds(text: str) -> list[int]:
    """``"0,1,2"`` -> [0, 1, 2]: comma-separated non-negative integers, no duplicates; else ValueError."""
    parts = [p.strip() for p in text.split(",")]
    if not all(p.isascii() and p.isdigit() for p in parts):  # no sign, no empty part
        raise ValueError(f"invalid --seeds {text!r}: give comma-separated non-negative integers, e.g. 0,1,2")
    seeds = [int(p) for p in parts]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"invalid --seeds {text!r}: a seed is given twice")
    return seeds


def seed_run_dir(run_root: Path, preset: str | None, seed: int) -> Path:
    """``<run_root>/<preset or 'learn'>-seed<seed>``."""
    return Path(run_root) / f"{preset or 'learn'}-seed{seed}"


def plan_run(seed: int, run_dir: Path, config: Config, derived=()) -> SeedRun:
    """What to do with one seed's run directory for ``config`` (whose total_steps is the budget).

    ``derived`` names settings computed from the budget rather than given (bench learn's
    epsilon_steps, 40 % of it): an existing run keeps its own, as train.py --resume does,
    so a run can be continued to a larger budget. Raises LearnError for a directory
    holding a run of another config, one without a checkpoint, or one trained past the budget.
    """
    run_dir = Path(run_dir)
    config = config.replace(run_dir=str(run_dir))
    if not (run_dir / "config.json").exists():
        return SeedRun(seed, run_dir, config, "new", 0)
    try:
        stored = rundir.read_config(run_dir)
    except FileError as e:  # a broken config.json
        raise LearnError(str(e)) from None
    differ = config_differences(stored, config, (*IGNORED, *derived))
    if differ:
        shown = "; ".join(f"{k} {getattr(stored, k)!r} there, {getattr(config, k)!r} here" for k in differ)
        raise LearnError(f"{run_dir} holds a run of another config ({shown}): "
                         "pass the flags it was made with, or another --run-root")
    try:
        meta = rundir.checkpoint_meta(run_dir)
    except FileError as e:  # a broken progress.json
        raise LearnError(str(e)) from None
    if meta is None:
        raise LearnError(f"{run_dir} holds a run without a checkpoint (stopped before its first one?): "
                         "delete it, or pass another --run-root")
    steps, total = int(meta["step"]), config.total_steps
    config = stored.continued(run_dir=str(run_dir), total_steps=total)
    # Training stops at the first multiple of num_envs at or past the budget.
    if steps >= total + config.num_envs:
        raise LearnError(f"{run_dir} holds a run trained for {steps} agent steps, past --total-steps {total}: "
                         f"pass --total-steps {steps} or more, or another --run-root")
    return SeedRun(seed, run_dir, config, "done" if steps >= total else "continue", steps)

