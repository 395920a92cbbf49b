"""Params export and full training-state checkpoints: msgpack, npy and JSON, nothing pickled.

``params.msgpack`` holds the online params (``flax.serialization``): the export to load
elsewhere with :func:`load_params`. A checkpoint is a directory ``checkpoint/step-N/``
with the learner state (msgpack; with an overlapped loop also the params the actors
act on, one update behind), the loop's counters and RNG states (progress.json) and a
``manifest.json`` naming the chunks of the replay buffer's (and the loop's) arrays in
``checkpoint/chunks/`` (see :mod:`jax_mario.storage.chunkstore`): a chunk that did not change
keeps its file, so a checkpoint writes about what was added since the last one.
``checkpoint/latest`` names the newest complete checkpoint. Every file is written to a
temporary name, fsynced and renamed; new chunks before the manifest, ``latest`` only once
the new directory is complete, and chunks no manifest names are deleted only after that,
so a kill at any moment leaves the previous checkpoint loadable.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import shutil
from pathlib import Path

import jax
import numpy as np
from flax import serialization, traverse_util

from jax_mario.learner.networks import head_of, init_params, stacked_members
from jax_mario.storage import chunkstore, half
from jax_mario.storage.files import FileError, atomic_write

FORMAT = 2  # 1: the arrays as npy files in the step directory, still read
CHUNKS = "chunks"  # checkpoint/chunks/: every checkpoint's array chunks, shared between them


def _read(path: Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise FileError(f"{path}: no such file") from None
    except OSError as e:
        raise FileError(f"{path}: cannot read ({e.strerror})") from None


def _restore_msgpack(path: Path) -> dict:
    try:
        return serialization.msgpack_restore(_read(path))
    except FileError:
        raise
    except Exception:
        raise FileError(f"{path}: not a msgpack file, or truncated") from None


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
    """Raise FileError unless ``restored`` has the keys and shapes of ``template``."""
    want = traverse_util.flatten_dict(serialization.to_state_dict(template), sep="/")
    if not isinstance(restored, dict):
        raise FileError(f"{path}: does not hold {what}")
    got = traverse_util.flatten_dict(restored, sep="/")
    missing, extra = sorted(set(want) - set(got)), sorted(set(got) - set(want))
    # The other head shows as dozens of missing and unexpected keys: name the cause instead.
    mismatch = head_mismatch(_head_in(got), _head_in(want))
    if mismatch:
        raise FileError(f"{path}: {mismatch}")
    if missing or extra:
        raise FileError(f"{path}: not {what} (missing {missing[:3]}, unexpected {extra[:3]})")
    for key, value in sorted(want.items()):  # the first mismatch in key order, whatever the dicts' order
        shape, dtype = np.shape(value), getattr(value, "dtype", None)
        if np.shape(got[key]) != shape:
            raise FileError(
                f"{path}: {key} has shape {np.shape(got[key])}, but {what} needs {shape}"
                + (" (another action count?)" if key.endswith(_OUTPUT_LAYERS) else "")
            )
        if dtype is not None and np.asarray(got[key]).dtype != dtype:
            raise FileError(f"{path}: {key} has dtype {np.asarray(got[key]).dtype}, expected {dtype}")


# -- params export ----------------------------------------------------------------------


def save_params(path: Path, params) -> None:
    """Write online params as msgpack (``flax.serialization.to_bytes``), atomically."""
    atomic_write(Path(path), serialization.to_bytes(params))


def load_params(path: Path, num_actions: int | None = None, dueling: bool | None = None):
    """Params saved by :func:`save_params`, checked against the Q-network they are for.

    The head (plain, or dueling as Wang et al. 2016) and the action count are read from
    the file; ``num_actions`` and ``dueling``, when given, must match them. Float16 params (``export.py
    --float16``) are widened to float32 (jax_mario.storage.half). A stack of K params
    (a snapshot ensemble) loads as one, every array with a leading axis of K. Play either with
    ``jax_mario.learner.ensemble.q_values(params, obs)``.
    """
    restored = half.widen(_restore_msgpack(Path(path)))
    try:
        found, found_dueling, features = head_of(restored)
        members = stacked_members(restored)
    except (ValueError, TypeError):
        raise FileError(f"{path}: does not hold Q-network params "
                              "(no params/Dense_1 or params/advantage)") from None
    mismatch = head_mismatch(found_dueling, dueling)
    if mismatch:
        raise FileError(f"{path}: {mismatch}")
    if num_actions is not None and found != num_actions:
        raise FileError(f"{path}: params are for {found} actions, but the action set has {num_actions}")
    template = jax.eval_shape(functools.partial(init_params, num_actions=found, dueling=found_dueling,
                                                features=features), jax.random.key(0))
    what = f"{'dueling ' if found_dueling else ''}Q-network params for {found} actions"
    if members:  # a snapshot ensemble (jax_mario.learner.ensemble): every array gains a leading axis of K
        template = jax.tree.map(lambda x: jax.ShapeDtypeStruct((members, *x.shape), x.dtype), template)
        what = f"a stack of {members} {what}"
    check_like(Path(path), template, restored, what)
    return jax.tree.map(jax.numpy.asarray, restored)


# -- training-state checkpoints ------------------------------------------------------------


@dataclasses.dataclass
class _Saved:
    """What a checkpoint root's ``latest`` held when this buffer was last saved there or loaded from it."""

    name: str  # the step directory
    manifest: dict
    mark: tuple | None  # the buffer's write mark then


# The hint travels with the buffer it describes (an attribute of it, per checkpoint root), so a
# new or another buffer never inherits one, and nothing outlives the buffer.
HINT = "_checkpoint_hints"


def _remember(root: Path, replay, saved: _Saved) -> None:
    """Keep ``saved`` as the hint of ``replay``'s next save under ``root``."""
    hints = replay.__dict__.setdefault(HINT, {})
    hints[str(root.resolve())] = saved


def forget(replay) -> None:
    """Drop ``replay``'s hints: its next save hashes every chunk (the checkpoint benchmark's reference)."""
    replay.__dict__.pop(HINT, None)


def _hints(root: Path, replay) -> tuple[dict, dict]:
    """(previous manifest entries, rows changed since) per array: the chunks a save need not hash.

    Only when ``latest`` still names the checkpoint this buffer was last saved to (or loaded
    from), and the buffer can tell which rows it wrote since; otherwise none: hash all.
    """
    saved = replay.__dict__.get(HINT, {}).get(str(root.resolve()))
    if saved is None or saved.mark is None or chunkstore.latest_name(root) != saved.name:
        return {}, {}
    rows = replay.rows_written_since(saved.mark)
    if rows is None:
        return {}, {}
    return saved.manifest["arrays"], {f"replay_{key}": value for key, value in rows.items()}


def _plan(chunks: Path, named: dict, previous: dict, changed: dict) -> tuple[dict, list]:
    """The manifest of ``named`` arrays and the chunk files not yet on disk."""
    manifest, writes = {"format": FORMAT, "arrays": {}}, []
    for stem, array in named.items():
        entry, todo = chunkstore.plan_array(chunks, stem, array, previous.get(stem), changed.get(stem))
        manifest["arrays"][stem] = entry
        writes.extend(todo)
    return manifest, writes


def save_checkpoint(run_dir: Path, step: int, learner, replay, progress: dict, arrays: dict,
                    acting_params=None) -> Path:
    """Write a complete checkpoint for ``step``, point ``checkpoint/latest`` at it, drop older ones.

    ``progress`` is JSON-able loop state; ``arrays`` are further numpy arrays to keep;
    ``acting_params``, when given, the params actors act on if they differ from the learner's.
    Chunks already on disk are not written again, and those the buffer did not write since
    the last checkpoint of this process not even hashed. Raises FileError (the previous
    checkpoint kept, this one's partial files removed) when a write fails, e.g. a full disk.
    """
    root = Path(run_dir) / "checkpoint"
    chunks = root / CHUNKS
    name = f"step-{step:010d}"
    mark = replay.write_mark() if hasattr(replay, "write_mark") else None
    replay_arrays, replay_meta = replay.state()
    named = {f"replay_{key}": value for key, value in replay_arrays.items()}
    named.update({f"array_{key}": value for key, value in arrays.items()})
    manifest, writes = _plan(chunks, named, *(_hints(root, replay) if mark is not None else ({}, {})))
    replay_meta["arrays"] = sorted(replay_arrays)
    meta = {"format": FORMAT, "step": step, "replay": replay_meta, "progress": progress, "arrays": sorted(arrays)}
    small = {"learner.msgpack": serialization.to_bytes(learner)}
    if acting_params is not None:
        small["acting.msgpack"] = serialization.to_bytes(acting_params)
    small["progress.json"] = json.dumps(meta).encode()
    small["manifest.json"] = json.dumps(manifest).encode()  # last: a step dir with it is complete
    chunkstore.commit(root, name, chunks, writes, small)
    for old in root.glob("step-*"):
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    # Only now that latest names the new checkpoint may the chunks no manifest names go.
    chunkstore.collect_garbage(chunks, chunkstore.referenced(manifest))
    _remember(root, replay, _Saved(name, manifest, mark))
    return root / name


def load_checkpoint(run_dir: Path, learner_template, replay) -> dict:
    """Restore the newest checkpoint into ``replay`` (in place, through its ``load_state``); return the rest.

    Returns ``{"learner": LearnerState, "acting": params or None, "progress": dict, "step": int,
    "arrays": dict}``; ``acting`` is None when the checkpoint has none (a sequential loop). Raises
    FileError naming the file when anything is missing, truncated or mismatched. Reads
    format 2 (arrays in checkpoint/chunks, every chunk's digest checked) and format 1 (npy files
    in the step directory).
    """
    root = Path(run_dir) / "checkpoint"
    latest = root / "latest"
    if not latest.exists():
        raise FileError(f"{latest}: no checkpoint found in {run_dir}")
    folder = root / _read(latest).decode().strip()
    if not folder.exists() and folder.with_name(folder.name + ".old").exists():
        folder = folder.with_name(folder.name + ".old")  # killed while saving the same step again
    meta_path = folder / "progress.json"
    try:
        meta = json.loads(_read(meta_path))
        step, progress, rmeta = meta["step"], meta["progress"], meta["replay"]
    except (ValueError, KeyError, TypeError):
        raise FileError(f"{meta_path}: not a checkpoint's progress file, or truncated") from None
    if meta.get("format") not in (1, FORMAT):
        raise FileError(f"{meta_path}: checkpoint format {meta.get('format')}, this code reads 1 and {FORMAT}")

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

    if meta["format"] == 1:
        load = lambda stem: _load_npy(folder / f"{stem}.npy")  # noqa: E731
        manifest = None
    else:
        load, manifest = _chunk_loader(folder, root / CHUNKS)
    replay_arrays = {key: load(f"replay_{key}") for key in rmeta.get("arrays", [])}
    try:
        replay.load_state(replay_arrays, rmeta)
    except (ValueError, KeyError) as e:
        raise FileError(f"{folder}: the replay buffer does not match: {e}") from None
    arrays = {key: load(f"array_{key}") for key in meta.get("arrays", [])}
    if manifest is not None:  # the buffer now holds exactly what the manifest describes: the next save's hint
        mark = replay.write_mark() if hasattr(replay, "write_mark") else None
        _remember(root, replay, _Saved(folder.name, manifest, mark))
    return {"learner": learner, "acting": acting, "progress": progress, "step": step, "arrays": arrays}


def _chunk_loader(folder: Path, chunks: Path):
    """(a function reading one array of the checkpoint by name, the manifest) of a format-2 step directory."""
    path = folder / "manifest.json"
    try:
        manifest = json.loads(_read(path))
        entries = manifest["arrays"]
    except (ValueError, KeyError, TypeError):
        raise FileError(f"{path}: not a checkpoint's manifest, or truncated") from None

    def load(stem: str) -> np.ndarray:
        if stem not in entries:
            raise FileError(f"{path}: names no array {stem}")
        return chunkstore.read_array(chunks, stem, entries[stem])

    return load, manifest


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise FileError(f"{path}: no such file") from None
    except (ValueError, OSError, EOFError):
        raise FileError(f"{path}: not an npy file, or truncated") from None
