"""bench.py checkpoint: an incremental checkpoint against a full rewrite, measured in the same run.

A buffer of N transitions is filled (vectorised, as jax_mario.bench.throughput fills one), a
first checkpoint written, K agent steps recorded through the buffer's own ``record``, and a
second checkpoint written: the incremental one, which writes the chunks those steps changed.
The reference is the same state written to an empty directory, every chunk hashed and
written; a third figure hashes every chunk again (no hint) but finds them all on disk.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def _record(buf, steps: int, length: int = 200) -> None:
    """``steps`` agent steps through ``record``, as the training loop adds them, of random frames
    that the buffer does not hold yet (chunks equal to stored ones would not be written again)."""
    rng = np.random.default_rng(1)
    pool = rng.integers(0, 256, (64, 4, 84, 84), dtype=np.uint8)
    for t in range(steps):
        if t % length == 0:
            buf.begin_episode(np.stack([pool[t % len(pool)][-1]] * pool.shape[1]))
        buf.record(int(rng.integers(5)), 1.0, pool[(t + 1) % len(pool)], t % length == length - 1, False)


def _files(folder: Path) -> dict[Path, int]:
    """Every file under ``folder`` and its size."""
    return {p: p.stat().st_size for p in folder.rglob("*") if p.is_file()}


def _timed_save(run_dir: Path, step: int, learner, buf) -> tuple[float, int]:
    """Seconds of one save_checkpoint and the bytes of the files it created."""
    from jax_mario.storage.checkpoint import save_checkpoint

    before = _files(run_dir) if run_dir.exists() else {}
    start = time.perf_counter()
    save_checkpoint(run_dir, step, learner, buf, {"steps": step}, {})
    seconds = time.perf_counter() - start
    return seconds, sum(size for p, size in _files(run_dir).items() if p not in before)


def bench_checkpoint(buffer_size: int = 1_000_000, replay: str = "frames", new_steps: int = 25_000,
                     where: str | None = None, progress=print) -> dict:
    """Seconds and bytes of an incremental checkpoint after ``new_steps`` agent steps against a
    full rewrite of the same state; ``ratio`` = incremental seconds / full seconds."""
    import jax
    from flax import serialization

    from jax_mario.bench.throughput import filled_frames, filled_stacks
    from jax_mario.learner.updates import create_state
    from jax_mario.replay.buffer import transition_bytes
    from jax_mario.replay.frames import frame_transition_bytes
    from jax_mario.storage.checkpoint import forget

    shape = (4, 84, 84)
    pool = np.random.default_rng(0).integers(0, 256, (64, *shape), dtype=np.uint8)
    progress(f"  filling a {replay} buffer of {buffer_size:,} transitions ...")
    buf = (filled_frames if replay == "frames" else filled_stacks)(buffer_size, pool)
    learner = create_state(jax.random.key(0), 5, "ddqn")  # params, target params, Adam's moments
    learner_bytes = len(serialization.to_bytes(learner))
    per_step = frame_transition_bytes(shape) if replay == "frames" else transition_bytes(shape)
    if where is not None:
        Path(where).mkdir(parents=True, exist_ok=True)
    top = Path(tempfile.mkdtemp(prefix="bench-checkpoint-", dir=where))
    try:
        inc, full = top / "incremental", top / "full"
        first_s, first_bytes = _timed_save(inc, 0, learner, buf)
        progress(f"  first checkpoint: {first_s:.2f} s, {first_bytes / 1e6:,.0f} MB")
        _record(buf, new_steps)
        inc_s, inc_bytes = _timed_save(inc, new_steps, learner, buf)
        progress(f"  incremental: {inc_s:.2f} s, {inc_bytes / 1e6:,.1f} MB")
        full_s, full_bytes = _timed_save(full, new_steps, learner, buf)
        progress(f"  full rewrite: {full_s:.2f} s, {full_bytes / 1e6:,.0f} MB")
        forget(buf)  # no hint: every chunk hashed, none written again
        hash_s, _ = _timed_save(inc, new_steps + 1, learner, buf)
    finally:
        shutil.rmtree(top, ignore_errors=True)
    needed = int(new_steps * per_step) + learner_bytes
    return {
        "benchmark": "checkpoint", "replay": replay, "buffer_size": buffer_size, "new_steps": new_steps,
        "first_seconds": first_s, "first_bytes": first_bytes,
        "incremental_seconds": inc_s, "incremental_bytes": inc_bytes,
        "full_seconds": full_s, "full_bytes": full_bytes, "hash_all_seconds": hash_s,
        "new_data_bytes": int(new_steps * per_step), "learner_bytes": learner_bytes,
        "bytes_over_needed": inc_bytes / needed, "ratio": inc_s / full_s,
    }


def print_checkpoint(res: dict) -> None:
    print(f"checkpoint benchmark: {res['replay']} replay of {res['buffer_size']:,} transitions, "
          f"{res['new_steps']:,} new agent steps between two checkpoints")
    print(f"  full rewrite, every chunk          {res['full_seconds']:7.2f} s  {res['full_bytes'] / 1e6:10,.1f} MB"
          "   (reference)")
    print(f"  incremental                        {res['incremental_seconds']:7.2f} s  "
          f"{res['incremental_bytes'] / 1e6:10,.1f} MB   ratio {res['ratio']:.3f}")
    print(f"  no hint: hash all, write the new   {res['hash_all_seconds']:7.2f} s")
    print(f"  incremental bytes / (new data {res['new_data_bytes'] / 1e6:,.1f} MB + params and optimizer "
          f"{res['learner_bytes'] / 1e6:,.1f} MB)   {res['bytes_over_needed']:.2f}x")
