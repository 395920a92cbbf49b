"""An experiment's grid of training runs: one trial per (variant, seed), each an ordinary run directory.

::

    EXP_DIR/
        sweep.json              the grid: variants, seeds, preset, the train.py flags they share
        <variant>-seed<k>/      exactly what bin/train.py writes (config.json, episodes.csv,
                                params.msgpack, checkpoint/), plus train.log and trial.json

The run directories are the only state: a trial is done when its checkpoint reached the
budget, to be continued when it has a checkpoint short of it (the Trainer's exact resume),
and new otherwise. Running the same sweep again therefore finishes the grid, whatever
stopped it. Nothing here imports Ray (jax_mario.experiments.sweep runs the trials).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jax_mario.analysis.episode_stats import flag_counts, from_start
from jax_mario.config import Config, config_differences
from jax_mario.presets import apply_preset
from jax_mario.storage import rundir
from jax_mario.storage.files import FileError, atomic_write

RECORD = "sweep.json"
RECENT = 20  # from-start episodes behind a progress line's "recent max x_pos"
BUDGET = ("total_steps", "episodes")  # a later command may raise them, as train.py --resume may


class SweepError(Exception):
    """The grid cannot run as asked (another grid in EXP_DIR, a bad seed range); one line."""


@dataclass(frozen=True)
class Trial:
    """One training run of the grid."""

    name: str  # "<variant>-seed<k>", its directory under EXP_DIR
    config: Config  # its run_dir set
    preset: str | None


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,5"`` and mixes such as ``"0-2,7"`` too; else SweepError."""
    seeds: list[int] = []
    for part in text.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if m is None or (m[2] is not None and int(m[2]) < int(m[1])):
            raise SweepError(f"invalid --seeds {text!r}: give seeds as 0-4, 0,1,2 or 0-2,7 (non-negative, "
                             "ranges low-high)")
        seeds += range(int(m[1]), int(m[2] or m[1]) + 1)
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"invalid --seeds {text!r}: a seed is given twice")
    return seeds


def make_grid(exp_dir: Path, variants: list[str], seeds: list[int], explicit: dict,
              preset: str | None) -> list[Trial]:
    """Every (variant, seed) trial: the preset's settings under the ``explicit`` train.py flags, as
    train.py builds a config; ValueError (the config's one-line message) for a bad value."""
    if len(set(variants)) != len(variants):
        raise SweepError(f"invalid --variants {' '.join(variants)}: a variant is given twice")
    trials = []
    for variant in variants:
        for seed in seeds:
            name = f"{variant}-seed{seed}"
            values = apply_preset(preset, {**explicit, "variant": variant, "seed": seed,
                                           "run_dir": str(Path(exp_dir) / name)})
            trials.append(Trial(name, Config(**values), preset))
    return trials


def grid_record(variants: list[str], seeds: list[int], explicit: dict, preset: str | None) -> dict:
    """What sweep.json holds: enough to tell whether a later command asks for the same grid."""
    return {"variants": list(variants), "seeds": list(seeds), "preset": preset, "flags": dict(sorted(explicit.items()))}


def claim(exp_dir: Path, record: dict) -> None:
    """Write sweep.json, or check that the one there records the same grid (else SweepError naming
    what differs): a second command with other settings must not mix its runs into this grid."""
    path = Path(exp_dir) / RECORD
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except ValueError as e:
            raise SweepError(f"{path}: not a sweep record ({e})") from None
        differ = [k for k in record if _unbudgeted(stored.get(k), k) != _unbudgeted(record[k], k)]
        if differ:
            shown = "; ".join(f"{k} {stored.get(k)!r} there, {record[k]!r} here" for k in differ)
            raise SweepError(f"{exp_dir} holds another sweep ({shown}): run it with its own settings, "
                             "or give another EXP_DIR")
    Path(exp_dir).mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps(record, indent=2).encode())


def _unbudgeted(value, key: str):
    return {k: v for k, v in value.items() if k not in BUDGET} if key == "flags" and value else value


def finished(config: Config, meta: dict | None) -> bool:
    """Whether a checkpoint's progress (rundir.checkpoint_meta) reached the config's budget."""
    if meta is None:
        return False
    steps, episodes = int(meta["step"]), int(meta["progress"]["episodes"])
    return episodes >= config.episodes or (config.total_steps is not None and steps >= config.total_steps)


def resumed_config(trial: Trial) -> Config:
    """The config a trial goes on with from its checkpoint: its stored one with this grid's budget
    (Config.continued: a larger budget does not move the schedules the run follows)."""
    stored = rundir.read_config(Path(trial.config.run_dir))
    return stored.continued(**{k: getattr(trial.config, k) for k in ("run_dir", *BUDGET)})


def status(trial: Trial) -> str:
    """``done``, ``continue`` (a checkpoint short of the budget) or ``new`` (no checkpoint yet).

    A directory of another config is a SweepError: its runs would not be this grid's.
    """
    run_dir = Path(trial.config.run_dir)
    if not (run_dir / "config.json").exists():
        return "new"
    try:
        stored = rundir.read_config(run_dir)
    except FileError as e:
        raise SweepError(str(e)) from None
    differ = config_differences(stored, trial.config, ("run_dir", *BUDGET))
    if differ:
        raise SweepError(f"{run_dir} holds a run of another config (differs in {', '.join(differ)}): "
                         "give another EXP_DIR")
    meta = rundir.checkpoint_meta(run_dir)
    if meta is None:
        return "new"  # stopped before its first checkpoint: nothing to continue from
    return "done" if finished(trial.config, meta) else "continue"


def summary(trial: Trial) -> dict:
    """A trial's progress from its episodes.csv: agent steps, mean max x_pos of its last RECENT
    from-start episodes (None before the first), flags from the level start, and its attempt.

    Agent steps are those of the last logged episode or of the last checkpoint, whichever is
    later: a finished run's final steps belong to an episode that never ended, so no row has them.
    """
    run_dir = Path(trial.config.run_dir)
    attempt = read_trial(run_dir).get("attempt", 0)
    if not (run_dir / "episodes.csv").exists():
        return {"steps": 0, "recent_max_x": None, "flags": 0, "attempt": attempt}
    episodes = rundir.read_episodes(run_dir)
    steps = max(int(episodes["agent_steps"][-1]) if episodes["agent_steps"] else 0, _checkpointed_steps(run_dir))
    recent = from_start(episodes)["max_x_pos"][-RECENT:]
    return {"steps": steps, "recent_max_x": float(np.mean(recent)) if recent else None,
            "flags": flag_counts(episodes)[0], "attempt": attempt}


def _checkpointed_steps(run_dir: Path) -> int:
    try:
        meta = rundir.checkpoint_meta(run_dir)
    except FileError:  # read between two writes: the next report has it
        return 0
    return int(meta["step"]) if meta else 0


def read_trial(run_dir: Path) -> dict:
    """trial.json: which attempt runs (or ran) the trial, in which process on which host."""
    path = Path(run_dir) / "trial.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def write_trial(run_dir: Path, **fields) -> None:
    atomic_write(Path(run_dir) / "trial.json", json.dumps(fields).encode())
