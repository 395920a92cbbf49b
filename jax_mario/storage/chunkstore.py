"""Content-addressed chunks of numpy arrays, for checkpoints that write only what changed.

An array is split along axis 0 into chunks of ``CHUNK_BYTES`` of rows (at most
``MAX_CHUNK_ROWS``; an array smaller than a chunk is one chunk, a 0-d array too), each an
npy file ``<array>-<index>-<digest>.npy`` in one folder, the digest blake2b (16 bytes)
of the file's bytes. An unchanged chunk keeps its name, so a checkpoint finds it already
on disk and does not write it again. A manifest entry describes one array: dtype, shape,
chunk rows and the ordered chunks (file, digest, bytes). Pure numpy, hashlib and JSON.

Saving is planned first (what to write, and how many bytes) and written second, so that
a failed write can say what the checkpoint needed. Reading checks every chunk's size,
digest, header, dtype and shape: a damaged chunk raises :class:`FileError` naming
the file, never a partial array.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import shutil
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jax_mario.storage.files import FileError, atomic_write, fsync_dir

CHUNK_BYTES = 8 << 20  # rows per chunk: 8 MiB of them ...
MAX_CHUNK_ROWS = 1 << 16  # ... but no more than this: a narrow per-transition array (4 bytes a row)
# would otherwise be a single 4 MB chunk, rewritten whole by every checkpoint for a few new rows.
DIGEST_SIZE = 16
_NAME = re.compile(r"^[A-Za-z0-9_]+$")


def latest_name(root: Path) -> str | None:
    """What ``root/latest`` names, or None."""
    try:
        return (root / "latest").read_text().strip()
    except OSError:
        return None


def saved_anything(root: Path) -> bool:
    """Whether checkpoint root ``root`` holds a checkpoint, or a step directory as complete as one
    (its manifest is written last); False for a run stopped before its first was saved."""
    return latest_name(root) is not None or any(Path(root).glob("step-*/manifest.json"))


class Pending(NamedTuple):
    """A chunk file to write: its name, the npy header and the array bytes (a view, not a copy)."""

    file: str
    header: bytes
    data: memoryview | bytes

    @property
    def nbytes(self) -> int:
        return len(self.header) + len(self.data)


def rows_per_chunk(shape: tuple[int, ...], itemsize: int) -> int:
    """Rows of one chunk of an array of ``shape``: CHUNK_BYTES of them, at least 1, at most MAX_CHUNK_ROWS."""
    row = itemsize * int(np.prod(shape[1:], dtype=np.int64))
    return int(min(MAX_CHUNK_ROWS, max(1, CHUNK_BYTES // max(row, 1))))


def chunk_bounds(length: int, rows: int) -> list[tuple[int, int]]:
    """The (start, stop) rows of each chunk of an array of ``length`` rows: one chunk when empty."""
    return [(a, min(a + rows, length)) for a in range(0, length, rows)] or [(0, 0)]


def _npy_header(chunk: np.ndarray) -> bytes:
    """The npy (version 1.0) header ``np.save`` would write before the chunk's bytes."""
    out = io.BytesIO()
    np.lib.format.write_array_header_1_0(out, np.lib.format.header_data_from_array_1_0(chunk))
    return out.getvalue()


def _raw(chunk: np.ndarray) -> memoryview | bytes:
    """The bytes of a C-contiguous chunk without copying them (memoryview cannot cast an empty one)."""
    return memoryview(chunk).cast("B") if chunk.size and chunk.ndim else chunk.tobytes()


def encode(name: str, index: int, chunk: np.ndarray) -> tuple[Pending, dict]:
    """Hash one chunk as the npy file it becomes; return the write and its manifest entry."""
    chunk = chunk if chunk.flags.c_contiguous else chunk.copy()  # not ascontiguousarray: it makes 0-d 1-d
    header, data = _npy_header(chunk), _raw(chunk)
    h = hashlib.blake2b(header, digest_size=DIGEST_SIZE)
    h.update(data)
    digest = h.hexdigest()
    pending = Pending(f"{name}-{index:06d}-{digest}.npy", header, data)
    return pending, {"file": pending.file, "digest": digest, "bytes": pending.nbytes}


def changed_chunks(ranges: list[tuple[int, int]], rows: int) -> set[int]:
    """Indices of the chunks of ``rows`` rows that the row ranges [start, stop) touch."""
    return {i for start, stop in ranges if stop > start for i in range(start // rows, (stop - 1) // rows + 1)}


def _on_disk(folder: Path, chunk: dict) -> bool:
    """Whether a chunk's file is on disk at its size: a cheap check that nothing deleted or
    truncated it (a full check would read it back; loading does)."""
    try:
        return (folder / chunk["file"]).stat().st_size == chunk["bytes"]
    except OSError:
        return False


def plan_array(folder: Path, name: str, array: np.ndarray, previous: dict | None = None,
               changed: list[tuple[int, int]] | None = None) -> tuple[dict, list[Pending]]:
    """The manifest entry of ``array`` and the chunk files to write for it.

    Without a hint every chunk is hashed. With ``previous`` (the entry the last checkpoint
    wrote for this array) and ``changed`` (the rows written since, a superset), a chunk that
    none of those rows touch and that covers the same rows as before reuses the previous
    entry unhashed. A hashed chunk whose file already exists, at its size, is not written.
    """
    if not _NAME.match(name):
        raise ValueError(f"cannot store an array named {name!r}: use letters, digits and _")
    array = np.asarray(array)
    if array.dtype.hasobject:
        raise ValueError(f"cannot store {name}: an object array (nothing is pickled)")
    if array.ndim == 0:  # a scalar: one chunk of the whole
        rows, bounds = 1, [(0, 1)]
    else:
        rows = rows_per_chunk(array.shape, array.dtype.itemsize)
        bounds = chunk_bounds(array.shape[0], rows)
    same_layout = (previous is not None and changed is not None and array.ndim > 0
                   and previous["dtype"] == array.dtype.str and previous["chunk_rows"] == rows
                   and tuple(previous["shape"][1:]) == array.shape[1:])
    old_bounds = chunk_bounds(previous["shape"][0], rows) if same_layout else []
    touched = changed_chunks(changed, rows) if same_layout else set()
    chunks, writes = [], []
    for i, (start, stop) in enumerate(bounds):
        # Reused unhashed only if no row written since touches it and it covers the same rows
        # (the last chunk of a buffer still filling grows).
        if (i < len(old_bounds) and i not in touched and old_bounds[i] == (start, stop)
                and _on_disk(folder, previous["chunks"][i])):
            chunks.append(previous["chunks"][i])
            continue
        pending, entry = encode(name, i, array[start:stop] if array.ndim else array)
        chunks.append(entry)
        if not _on_disk(folder, entry):
            writes.append(pending)
    entry = {"dtype": array.dtype.str, "shape": list(array.shape), "chunk_rows": rows, "chunks": chunks}
    return entry, writes


def write_chunk(folder: Path, pending: Pending) -> Path:
    """Write one chunk file through a temporary name, fsynced, then renamed. The caller fsyncs
    the folder once after all of them (before the manifest naming them is written)."""
    path = folder / pending.file
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(pending.header)
        f.write(pending.data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def commit(root: Path, name: str, chunks: Path, writes: list, small: dict) -> None:
    """Write a checkpoint ``root/name``: the new chunks (fsynced, renamed, the folder fsynced),
    then ``name.tmp`` with the ``small`` files in their order, renamed ``name``, then
    ``root/latest`` naming it. On an OSError undo what is not the latest checkpoint
    and raise FileError saying what could not be written and what this one needed."""
    tmp, final, aside = root / (name + ".tmp"), root / name, root / (name + ".old")
    needed = sum(w.nbytes for w in writes) + sum(len(data) for data in small.values())
    written, current, published = [], chunks, False
    try:
        chunks.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for pending in writes:
            current = chunks / pending.file
            written.append(current)
            write_chunk(chunks, pending)
        fsync_dir(chunks)
        for fname, data in small.items():
            current = tmp / fname
            atomic_write(current, data)
        current = final
        if final.exists():  # the same step saved again: loading falls back to the aside copy meanwhile
            shutil.rmtree(aside, ignore_errors=True)
            os.replace(final, aside)
        os.replace(tmp, final)
        published = True
        fsync_dir(root)
        current = root / "latest"
        atomic_write(current, name.encode())
    except OSError as e:
        # Unless the new checkpoint is already the latest (published under the name latest held,
        # the same step saved again), nothing of it may stay: no manifest names its new chunks.
        if not (published and latest_name(root) == name):
            shutil.rmtree(final if published else tmp, ignore_errors=True)
            if aside.exists() and not final.exists():
                os.replace(aside, final)
            for path in written:
                path.unlink(missing_ok=True)
                path.with_name(path.name + ".tmp").unlink(missing_ok=True)
        raise FileError(f"{e.filename or current}: cannot write ({e.strerror or e}); this checkpoint "
                              f"needed {needed:,} bytes, the previous one is kept") from None
    shutil.rmtree(aside, ignore_errors=True)


def referenced(manifest: dict) -> set[str]:
    """The chunk file names a manifest names."""
    return {c["file"] for entry in manifest["arrays"].values() for c in entry["chunks"]}


def collect_garbage(folder: Path, keep: set[str]) -> None:
    """Delete the chunk files (and temporary files) of ``folder`` that ``keep`` does not name."""
    for path in folder.iterdir():
        if path.name not in keep and path.name.endswith((".npy", ".tmp")):
            path.unlink(missing_ok=True)


def _read_chunk(path: Path, chunk: dict) -> bytes:
    """A chunk file's bytes, checked for its size and digest."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileError(f"{path}: no such file (a chunk of the checkpoint)") from None
    except OSError as e:
        raise FileError(f"{path}: cannot read ({e.strerror})") from None
    if len(data) != chunk["bytes"]:
        raise FileError(f"{path}: truncated or damaged: {len(data)} bytes, the manifest says {chunk['bytes']}")
    if hashlib.blake2b(data, digest_size=DIGEST_SIZE).hexdigest() != chunk["digest"]:
        raise FileError(f"{path}: damaged: its blake2b digest does not match the manifest")
    return data


def _parse_npy(path: Path, data: bytes, dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    """The array of an npy file's bytes (read-only view), which must have ``dtype`` and ``shape``."""
    f, fmt = io.BytesIO(data), np.lib.format
    try:
        version = fmt.read_magic(f)
        read_header = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}[version]
        got_shape, fortran, got_dtype = read_header(f)
    except (ValueError, SyntaxError, EOFError, KeyError):
        raise FileError(f"{path}: not an npy file") from None
    if fortran or got_dtype != dtype or tuple(got_shape) != shape or len(data) - f.tell() != dtype.itemsize * int(
            np.prod(shape, dtype=np.int64)):
        raise FileError(f"{path}: holds {got_dtype}{list(got_shape)}, the manifest says {dtype}{list(shape)}")
    return np.frombuffer(data, dtype, offset=f.tell()).reshape(shape)


def read_array(folder: Path, name: str, entry: dict) -> np.ndarray:
    """Assemble array ``name`` from its manifest entry's chunks in ``folder``, checking each."""
    try:
        dtype, shape, rows = np.dtype(entry["dtype"]), tuple(entry["shape"]), entry["chunk_rows"]
        chunks = entry["chunks"]
    except (KeyError, TypeError, ValueError):
        raise FileError(f"{folder}: the manifest's entry for {name} is damaged") from None
    bounds = chunk_bounds(shape[0], rows) if shape else [(0, 1)]
    if len(chunks) != len(bounds):
        raise FileError(f"{folder}: the manifest lists {len(chunks)} chunks for {name}, "
                              f"its shape needs {len(bounds)}")
    out = np.empty(shape, dtype)
    for chunk, (start, stop) in zip(chunks, bounds):
        path = folder / chunk["file"]
        piece = _parse_npy(path, _read_chunk(path, chunk), dtype, (stop - start, *shape[1:]) if shape else ())
        if shape:
            out[start:stop] = piece
        else:
            out[...] = piece
    return out
