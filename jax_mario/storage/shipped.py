"""A shipped agent: a params file and, beside it, the config it was trained with.

``bin/export.py RUN_DIR --params best --out models/NAME.msgpack`` copies a run's params (its
last, or its best evaluation's, jax_mario.training.evaluation) to ``NAME.msgpack`` and writes
``NAME.json`` next to it: the run's config.json record (settings, preset, versions, commit),
where the params came from, and with ``--figures`` the evaluations that measured them
(``bin/evaluate.py --json`` results, each naming the params it played by :func:`params_digest`,
so that a figure cannot be recorded beside other params than its own). The params file stays a plain ``flax.serialization`` msgpack
that anyone can restore without this package; ``bin/evaluate.py NAME.msgpack`` reads the JSON
to play it on its own level, action set, frame skip and head.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

from jax_mario.config import Config
from jax_mario.storage import half, rundir
from jax_mario.storage.files import FileError, atomic_write


def config_path(params_path: Path) -> Path:
    """Where a params file's config lives: beside it, the same name with .json."""
    return Path(params_path).with_suffix(".json")


def read_model_config(params_path: Path) -> Config | None:
    """The config beside a params file, or None for a bare one. FileError for a broken one.

    Params a run kept with an evaluation's row beside them (best.msgpack and best.json, clear.msgpack,
    snapshots/clear-STEP.msgpack) play with the config of the run whose directory holds them."""
    path = config_path(params_path)
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text())
        if _is_row(record):
            run = next((d for d in Path(params_path).resolve().parents[:2] if (d / "config.json").exists()), None)
            if run is not None:
                return rundir.read_config(run)
        return Config.from_dict(record["config"])
    except (ValueError, KeyError, TypeError) as e:
        raise FileError(f"{path}: not a model's config ({e})") from None


def params_digest(params) -> str:
    """The sha256 of params as ``flax.serialization.to_bytes`` writes them: which params a figure measured."""
    from flax import serialization

    return hashlib.sha256(serialization.to_bytes(params)).hexdigest()


FIGURE_KEYS = ("epsilon", "sticky", "episodes", "seed", "win_rate", "win_rate_ci", "mean_max_x_pos", "max_max_x_pos",
               "world", "stage")


def read_figures(paths, digest: str) -> list[dict]:
    """The evaluations in ``paths`` (evaluate.py --json results) as a model's record keeps them, without
    their episodes; FileError, one line, for one that is unreadable or measured other params."""
    figures = []
    for path in map(Path, paths):
        try:
            result = json.loads(path.read_text())
            measured = result.get("params_sha256")
            missing = [k for k in FIGURE_KEYS if k not in result]
        except (OSError, ValueError, AttributeError) as e:
            raise FileError(f"{path}: not an evaluation's JSON ({e})") from None
        if missing or measured is None:
            raise FileError(f"{path}: not an evaluate.py --json result of params (no {(missing or ['params_sha256'])[0]})")
        if measured != digest:
            raise FileError(f"{path}: measured other params (sha256 {measured[:12]}...), not those exported "
                            f"({digest[:12]}...)")
        figures.append({"file": str(path), **{k: result[k] for k in FIGURE_KEYS}, "envs": result.get("envs")})
    return figures


def export(run_dir: Path, which: str, out: Path, ensemble: list[Path] = (), figures: list[Path] = (),
           float16: bool = False) -> dict:
    """Copy run ``which`` params (``last``, ``best`` or ``clear``) to ``out`` and write its config beside
    it; the record written. With ``ensemble``, params files of the same network (snapshots of the run),
    ``out`` is the stack of them all, run's first (jax_mario.learner.ensemble), and the record lists each with
    the evaluation row beside it, if any. With ``figures``, evaluate.py --json results of exactly these
    params (:func:`read_figures`); with ``float16``, written at half precision (jax_mario.storage.half), the figures
    then of the half-precision file. FileError, with nothing written, when the run has no such params, a
    member is another network or a figure is not of these params."""
    run_dir, out = Path(run_dir), Path(out)
    source = run_dir / rundir.PARAMS_FILES[which]
    if not source.exists():
        raise FileError(f"{source}: no such file"
                              + (f" ({rundir.MISSING[which]})" if which in rundir.MISSING else ""))
    config = rundir.read_config(run_dir)  # a one-line FileError for a run without a readable config
    record = json.loads((run_dir / "config.json").read_text())
    chosen = rundir.read_best(run_dir, which) if which in rundir.CHOSEN_ROWS else None
    steps = chosen["agent_steps"] if chosen else rundir.trained_so_far(run_dir)[0]
    record["model"] = {"run_dir": str(run_dir), "params": which, "agent_steps": steps, "chosen_by": chosen}
    # A plain export copies the file's bytes; only a stack to write or figures to check need the params.
    params = load_policy(source, None, config.dueling, ensemble) if ensemble or figures or float16 else None
    if float16:
        params = half.to_half(params)
        record["model"]["dtype"] = "float16"
    if figures:  # of the params as evaluate.py plays them: a half-precision file widened to float32
        record["model"]["figures"] = read_figures(figures, params_digest(half.widen(params)))
    out.parent.mkdir(parents=True, exist_ok=True)
    if ensemble or float16:
        from jax_mario.storage.checkpoint import save_params

        save_params(out, params)
        if ensemble:
            record["model"]["ensemble"] = [{"path": str(p), "chosen_by": _evaluation_row(Path(p))} for p in ensemble]
    else:
        shutil.copyfile(source, out)
    atomic_write(config_path(out), json.dumps(record, indent=2).encode())
    return record


def _evaluation_row(params_path: Path) -> dict | None:
    """The evaluation row kept beside a snapshot (``clear-STEP.json`` beside ``clear-STEP.msgpack``), or None."""
    path = config_path(params_path)
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return row if _is_row(row) else None


def _is_row(record) -> bool:
    """Whether a JSON record is an evaluation's row (best.json, clear.json, a snapshot's), not a model's."""
    return isinstance(record, dict) and "agent_steps" in record and "config" not in record


def load_policy(params_path: Path, num_actions: int | None, dueling: bool | None, ensemble=None):
    """The params a command plays: ``params_path``'s, or with ``ensemble`` (paths) the stack of them and
    every listed file's. FileError, one line, for a file that is not the same network."""
    from jax_mario.learner.ensemble import stack, unstack
    from jax_mario.storage.checkpoint import load_params

    params = load_params(params_path, num_actions, dueling)
    if not ensemble:
        return params
    members = unstack(params)
    for path in ensemble:
        members += unstack(load_params(Path(path), num_actions, dueling))
    try:
        return stack(members)
    except ValueError as e:
        raise FileError(f"--ensemble: {e}") from None
