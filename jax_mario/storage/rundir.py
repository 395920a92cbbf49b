"""The run directory: config.json, episodes.csv and TensorBoard events, and how far its checkpoint got.

::

    runs/<variant>-<world>-<stage>-seed<seed>-<timestamp>/
        config.json        every setting, package versions, git commit, device
        episodes.csv       a row an episode
        tb/                TensorBoard events (tensorboardX: needs neither torch nor TensorFlow)
        params.msgpack     the online params, the export (see checkpoint.load_params)
        checkpoint/        the full training state for exact resume
        evaluate.json      evaluations from the level start (bin/evaluate.py --save), by epsilon
        evaluations.csv    a row per evaluation during training (--eval-every; jax_mario.training.evaluation)
        best.msgpack       the params of the best of those evaluations, and best.json its row
"""

from __future__ import annotations

import csv
import datetime
import json
import subprocess
from importlib import metadata
from pathlib import Path

from jax_mario.config import Config
from jax_mario.storage.files import FileError, atomic_write

CSV_COLUMNS = ("episode", "agent_steps", "wall_seconds", "reward", "max_x_pos", "end_x_pos", "flag_get", "length",
               "epsilon", "mean_loss", "mean_q", "mean_abs_td", "steps_per_s", "start_x_pos", "restarted")
# The params files a run writes: its last online params, its best evaluation's and those of its
# latest evaluation whose greedy episode cleared the level (jax_mario.training.evaluation); each chosen
# one's evaluation row beside it.
BEST, BEST_ROW = "best.msgpack", "best.json"
CLEAR, CLEAR_ROW = "clear.msgpack", "clear.json"
AVERAGE = "average.msgpack"  # --average-updates: the moving average of the online params, beside them
PARAMS_FILES = {"last": "params.msgpack", "best": BEST, "clear": CLEAR, "average": AVERAGE}
CHOSEN_ROWS = {"best": BEST_ROW, "clear": CLEAR_ROW}
# Why a chosen params file can be missing: the one reason evaluate.py, perturb.py and export.py give.
MISSING = {"best": "the run was trained without --eval-every, or has not reached its first evaluation",
           "clear": "no evaluation's greedy episode has reached the flag and cleared the level, or the run has "
                    "no --eval-every",
           "average": "the run was trained without --average-updates"}
PACKAGES = ("jax", "jaxlib", "flax", "optax", "gymnasium", "gym-super-mario-bros", "nes-py", "numpy")


def default_run_dir(config: Config, root: str = "runs") -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{config.variant}-{config.world}-{config.stage}-seed{config.seed}-{stamp}"


def device_description() -> str:
    import jax  # here, so reading a run directory (and the CLI's argument errors) loads no JAX

    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d.platform)}"


def git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def versions() -> dict:
    found = {}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    return found


def write_config(run_dir: Path, config: Config, preset: str | None = None, extra: dict | None = None) -> None:
    """config.json: the settings, the preset they started from (null for none), the package versions,
    the git commit and the device; ``extra`` keys beside them (a fine-tune's ``init_params_sha256``)."""
    record = {"config": config.to_dict(), "preset": preset, "versions": versions(), "git_commit": git_commit(),
              "device": device_description(), **(extra or {})}
    atomic_write(Path(run_dir) / "config.json", json.dumps(record, indent=2).encode())


def discard_outputs(run_dir: Path) -> None:
    """Remove what a run wrote besides its config.json (its logs, TensorBoard events, params and
    best snapshot), so that starting it again leaves no stale file: only for a run without a
    checkpoint, whose outputs nothing can continue."""
    import shutil

    run_dir = Path(run_dir)
    for name in ("episodes.csv", "evaluations.csv", *PARAMS_FILES.values(), *CHOSEN_ROWS.values(), "evaluate.json"):
        (run_dir / name).unlink(missing_ok=True)
    shutil.rmtree(run_dir / "tb", ignore_errors=True)


def read_best(run_dir: Path, which: str = "best") -> dict | None:
    """The row of the evaluation whose params ``which`` (best, clear) holds; None if the run has none."""
    path = Path(run_dir) / CHOSEN_ROWS[which]
    return json.loads(path.read_text()) if path.exists() else None


def read_preset(run_dir: Path) -> str | None:
    """config.json's top-level ``preset`` key (None for a run without one)."""
    read_config(run_dir)  # a one-line FileError for a broken config.json
    return json.loads((Path(run_dir) / "config.json").read_text()).get("preset")


def read_config(run_dir: Path) -> Config:
    """The Config a run was started with, from its config.json (its ``preset`` key is only a record)."""
    path = Path(run_dir) / "config.json"
    if not path.exists():
        raise FileError(f"{path}: no such file (is {run_dir} a run directory?)")
    try:
        return Config.from_dict(json.loads(path.read_text())["config"])
    except (ValueError, KeyError, TypeError) as e:
        raise FileError(f"{path}: not a run's config ({e})") from None


def checkpoint_meta(run_dir: Path) -> dict | None:
    """The newest checkpoint's progress.json (``step``: agent steps, ``progress``: the loop's
    state, its ``wall`` the training seconds), or None when the run has no checkpoint; a
    FileError for one that cannot be read (a run read between two writes, say)."""
    latest = Path(run_dir) / "checkpoint" / "latest"
    if not latest.exists():
        return None
    path = latest.parent / latest.read_text().strip() / "progress.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise FileError(f"{path}: cannot read the checkpoint's progress ({e})") from None


def trained_so_far(run_dir: Path) -> tuple[int, float]:
    """Agent steps and training wall seconds of the run so far, over all its sessions (its checkpoint's)."""
    meta = checkpoint_meta(run_dir)
    return (int(meta["step"]), float(meta["progress"]["wall"])) if meta is not None else (0, 0.0)


EVAL_COLUMNS = ("agent_steps", "episodes", "wall_seconds", "greedy_flag", "greedy_max_x", "win_rate", "mean_max_x",
                "best_max_x", "eval_seconds")


class CsvLog:
    """A CSV file of ``columns``, one flushed row at a time; on resume cut back to ``keep_rows`` rows
    (the checkpoint's), so the rows a resumed run writes are those of a run that never stopped."""

    def __init__(self, path: Path, columns: tuple[str, ...], keep_rows: int | None = None):
        self.path, self.columns = Path(path), columns
        if keep_rows is None or not self.path.exists():
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(columns)
        else:
            # Bytes, not text: reading text would turn the csv module's \r\n row ends into \n.
            lines = self.path.read_bytes().splitlines(keepends=True)[: keep_rows + 1]
            atomic_write(self.path, b"".join(lines))
        self._file = open(self.path, "a", newline="")
        self._writer = csv.writer(self._file)

    def write(self, row: dict) -> None:
        self._writer.writerow([row[c] for c in self.columns])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def episode_log(run_dir: Path, keep_rows: int | None = None) -> CsvLog:
    """episodes.csv, a row an episode."""
    return CsvLog(Path(run_dir) / "episodes.csv", CSV_COLUMNS, keep_rows)


def _read_csv(path: Path, columns: tuple[str, ...], run_dir: Path) -> dict:
    if not path.exists():
        raise FileError(f"{path}: no such file (is {run_dir} a run directory?)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    # Logs written before frontier restarts lack their columns: every episode began at the level start.
    return {c: [float(r[c]) if c in r else 0.0 for r in rows] for c in columns}


def until_step(columns: dict, until: int | None) -> dict:
    """Only the rows logged at or before agent step ``until`` (all of them for None): a longer run
    read at a shorter budget, as if it had stopped there (its seed's 300,000 steps of a 1M run)."""
    if until is None:
        return columns
    keep = [s <= until for s in columns["agent_steps"]]
    return {c: [v for v, k in zip(values, keep) if k] for c, values in columns.items()}


def read_episodes(run_dir: Path, until: int | None = None) -> dict:
    """episodes.csv as columns of floats (with ``until``, the episodes that ended by that agent step)."""
    return until_step(_read_csv(Path(run_dir) / "episodes.csv", CSV_COLUMNS, run_dir), until)


def read_evaluations(run_dir: Path, until: int | None = None) -> dict:
    """evaluations.csv (written with --eval-every) as columns of floats (with ``until``, the
    evaluations at or before that agent step); FileError without one."""
    path = Path(run_dir) / "evaluations.csv"
    if not path.exists():
        raise FileError(f"{path}: no such file (the run was trained without --eval-every?)")
    return until_step(_read_csv(path, EVAL_COLUMNS, run_dir), until)


EVALUATIONS = "evaluate.json"


def evaluation_key(epsilon: float) -> str:
    """The key of an evaluation at ``epsilon`` in evaluate.json: "epsilon 0.02", "epsilon 0"."""
    return f"epsilon {epsilon:g}"


def _evaluations(run_dir: Path) -> tuple[Path, dict]:
    """evaluate.json's path and its evaluations ({} before the first)."""
    path = Path(run_dir) / EVALUATIONS
    return path, json.loads(path.read_text()) if path.exists() else {}


def with_settings(result: dict, config: Config, seed: int, source: str | None, record: str | None,
                  sticky: float = 0.0) -> dict:
    """``result`` (jax_mario.playback.episodes.evaluate's) with what it was played under, as evaluate.json keeps it:
    the level, the stall truncation, the seed, the params' source, the recording, if any, and the
    sticky-action probability (0: the paper's deterministic emulator)."""
    return {**result, "world": config.world, "stage": config.stage, "stall_steps": config.stall_steps,
            "seed": seed, "source": source, "record": record, "sticky": sticky}


def save_evaluation(run_dir: Path, result: dict) -> Path:
    """Add ``result`` (jax_mario.playback.episodes.evaluate's, with its ``epsilon``) to the run's evaluate.json
    under :func:`evaluation_key`, replacing an older one at that epsilon and keeping the others."""
    path, saved = _evaluations(run_dir)
    saved[evaluation_key(result["epsilon"])] = result
    atomic_write(path, json.dumps(saved, indent=1).encode())
    return path


def read_evaluation(run_dir: Path, epsilon: float) -> dict:
    """The run's saved evaluation at ``epsilon``; ValueError saying how to make one if there is none."""
    path, saved = _evaluations(run_dir)
    key = evaluation_key(epsilon)
    if key not in saved:
        has = f"{path} has {', '.join(saved) or 'none'}" if path.exists() else f"no {path}"
        raise ValueError(f"no evaluation at epsilon {epsilon:g} ({has}); make one with: python bin/evaluate.py "
                         f"{run_dir} --episodes 20 --epsilon {epsilon:g} --save")
    return saved[key]
