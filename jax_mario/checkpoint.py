"""Params export and full training-state checkpoints: msgpack, npy and JSON, nothing pickled.

``params.msgpack`` holds the online params (``flax.serialization``): the export to load
elsewhere with :func:`load_params`. A checkpoint is a directory ``checkpoint/step-N/``
with the learner state (msgpack; with an overlapped loop also the params the actors
act on, one update behind), the replay buffer's arrays (npy) and the loop's
counters and RNG states (JSON); ``checkpoint/latest`` names the newest complete one.
Every file is written to a temporary name, fsynced and renamed, and ``latest`` moves
only once the new directory is complete, so a kill at any moment leaves the previous
checkpoint loadable.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
from pathlib import Path

import jax
import numpy as np
from flax import serialization, traverse_util

from jax_mario.networks import head_of, init_params

FORMAT = 1


class CheckpointError(Exception):
    """A params file or checkpoint that is missing, truncated or does not match."""


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file, fsync, rename."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _read(path: Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such file") from None
    except OSError as e:
        raise CheckpointError(f"{path}: cannot read ({e.strerror})") from None


def _restore_msgpack(path: Path) -> dict:
    try:
        return serialization.msgpack_restore(_read(path))
    except CheckpointError:
        raise
    except Exception:
        raise CheckpointError(f"{path}: not a msgpack file, or truncated") from None


_OUTPUT_LAYERS = ("Dense_1/kernel", "Dense_1/bias", "advantage/kernel", "advantage/bias")


def _head_in(flat_keys) -> bool | None:
    """Whether flattened state-dict keys hold the dueling head (True), the plain one (False), or neither.

    Learner states nest params under params/, target_params/ and Adam's moments: any
    key path with an ``advantage`` layer (or a ``Dense_1``) tells.
    """
    layers = {part for key in flat_keys for part in key.split("/")}
    return True if "advantage" in layers else False if "Dense_1" in layers else None


def head_mismatch(found: bool | None, wanted: bool | None) -> str | None:
    """The one-line reason params of one head cannot stand in for the other, or None if they can."""
    if found is None or wanted is None or found == wanted:
        return None
    name = {True: "dueling", False: "plain"}
    return f"params are for the {name[found]} head, but the config asks for the {name[wanted]} one"


def check_like(path: Path, template, restored, what: str) -> None:
    """Raise CheckpointError unless ``restored`` has the keys and shapes of ``template``."""
    want = traverse_util.flatten_dict(serialization.to_state_dict(template), sep="/")
    if not isinstance(restored, dict):
        raise CheckpointError(f"{path}: does not hold {what}")
    got = traverse_util.flatten_dict(restored, sep="/")
    missing, extra = sorted(set(want) - set(got)), sorted(set(got) - set(want))
    # The other head shows as dozens of missing and unexpected keys: name the cause instead.
    mismatch = head_mismatch(_head_in(got), _head_in(want))
    if mismatch:
        raise CheckpointError(f"{path}: {mismatch}")
    if missing or extra:
        raise CheckpointError(f"{path}: not {what} (missing {missing[:3]}, unexpected {extra[:3]})")
    for key, value in want.items():
        shape, dtype = np.shape(value), getattr(value, "dtype", None)
        if np.shape(got[key]) != shape:
            raise CheckpointError(
                f"{path}: {key} has shape {np.shape(got[key])}, but {what} needs {shape}"
                + (" (another action count?)" if key.endswith(_OUTPUT_LAYERS) else "")
            )
        if dtype is not None and np.asarray(got[key]).dtype != dtype:
            raise CheckpointError(f"{path}: {key} has dtype {np.asarray(got[key]).dtype}, expected {dtype}")


# -- params export ----------------------------------------------------------------------


def save_params(path: Path, params) -> None:
    """Write online params as msgpack (``flax.serialization.to_bytes``), atomically."""
    atomic_write(Path(path), serialization.to_bytes(params))


def load_params(path: Path, num_actions: int | None = None, dueling: bool | None = None):
    """Params saved by :func:`save_params`, checked against the Q-network they are for.

    The head (plain, or dueling as Wang et al. 2016) and the action count are read from
    the file; ``num_actions`` and ``dueling``, when given, must match them. Use the params
    with ``jax_mario.networks.q_network(*jax_mario.networks.head_of(params)).apply(params, obs)``.
    """
    restored = _restore_msgpack(Path(path))
    try:
        found, found_dueling = head_of(restored)
    except ValueError:
        raise CheckpointError(f"{path}: does not hold Q-network params "
                              "(no params/Dense_1 or params/advantage)") from None
    mismatch = head_mismatch(found_dueling, dueling)
    if mismatch:
        raise CheckpointError(f"{path}: {mismatch}")
    if num_actions is not None and found != num_actions:
        raise CheckpointError(f"{path}: params are for {found} actions, but the action set has {num_actions}")
    template = jax.eval_shape(functools.partial(init_params, num_actions=found, dueling=found_dueling),
                              jax.random.key(0))
    head = "dueling " if found_dueling else ""
    check_like(Path(path), template, restored, f"{head}Q-network params for {found} actions")
    return jax.tree.map(jax.numpy.asarray, restored)


# -- training-state checkpoints ------------------------------------------------------------


def save_checkpoint(run_dir: Path, step: int, learner, replay, progress: dict, arrays: dict,
                    acting_params=None) -> Path:
    """Write a complete checkpoint for ``step``, point ``checkpoint/latest`` at it, drop older ones.

    ``progress`` is JSON-able loop state; ``arrays`` are further numpy arrays to keep;
    ``acting_params``, when given, the params actors act on if they differ from the learner's.
    """
    root = Path(run_dir) / "checkpoint"
    root.mkdir(parents=True, exist_ok=True)
    name = f"step-{step:010d}"
    tmp = root / (name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    atomic_write(tmp / "learner.msgpack", serialization.to_bytes(learner))
    if acting_params is not None:
        atomic_write(tmp / "acting.msgpack", serialization.to_bytes(acting_params))
    replay_arrays, replay_meta = replay.state()
    named = {f"replay_{key}": value for key, value in replay_arrays.items()}
    named.update({f"array_{key}": value for key, value in arrays.items()})
    for stem, array in named.items():
        with open(tmp / f"{stem}.npy", "wb") as f:
            np.save(f, array, allow_pickle=False)
            f.flush()
            os.fsync(f.fileno())
    replay_meta["arrays"] = sorted(replay_arrays)
    meta = {"format": FORMAT, "step": step, "replay": replay_meta, "progress": progress, "arrays": sorted(arrays)}
    atomic_write(tmp / "progress.json", json.dumps(meta).encode())
    final = root / name
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    _fsync_dir(root)
    atomic_write(root / "latest", name.encode())
    for old in root.glob("step-*"):
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return final


def load_checkpoint(run_dir: Path, learner_template, replay) -> dict:
    """Restore the newest checkpoint into ``replay`` (in place, through its ``load_state``); return the rest.

    Returns ``{"learner": LearnerState, "acting": params or None, "progress": dict, "step": int,
    "arrays": dict}``; ``acting`` is None when the checkpoint has none (a sequential loop). Raises
    CheckpointError naming the file when anything is missing, truncated or mismatched.
    """
    root = Path(run_dir) / "checkpoint"
    latest = root / "latest"
    if not latest.exists():
        raise CheckpointError(f"{latest}: no checkpoint found in {run_dir}")
    folder = root / _read(latest).decode().strip()
    meta_path = folder / "progress.json"
    try:
        meta = json.loads(_read(meta_path))
        step, progress, rmeta = meta["step"], meta["progress"], meta["replay"]
    except (ValueError, KeyError, TypeError):
        raise CheckpointError(f"{meta_path}: not a checkpoint's progress file, or truncated") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{meta_path}: checkpoint format {meta.get('format')}, this code reads {FORMAT}")

    learner_path = folder / "learner.msgpack"
    restored = _restore_msgpack(learner_path)
    check_like(learner_path, learner_template, restored, "the learner state of this config")
    learner = serialization.from_state_dict(learner_template, restored)
    acting = None
    acting_path = folder / "acting.msgpack"
    if acting_path.exists():
        restored = _restore_msgpack(acting_path)
        check_like(acting_path, learner.params, restored, "the acting params of this config")
        acting = serialization.from_state_dict(learner.params, restored)

    replay_arrays = {key: _load_npy(folder / f"replay_{key}.npy") for key in rmeta.get("arrays", [])}
    try:
        replay.load_state(replay_arrays, rmeta)
    except (ValueError, KeyError) as e:
        raise CheckpointError(f"{folder}: the replay buffer does not match: {e}") from None
    arrays = {key: _load_npy(folder / f"array_{key}.npy") for key in meta.get("arrays", [])}
    return {"learner": learner, "acting": acting, "progress": progress, "step": step, "arrays": arrays}


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such file") from None
    except (ValueError, OSError, EOFError):
        raise CheckpointError(f"{path}: not an npy file, or truncated") from None
