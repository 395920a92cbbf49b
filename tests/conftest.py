"""Test-session setup shared by every test module."""

import os
from pathlib import Path

# XLA's persistent compilation cache: the many subprocesses (train.py, process actors, Ray
# workers) compile the same update and policy; with the cache only the first one does, and a
# second `make test` compiles nothing. Executables are the same either way, so runs stay
# bit-identical. Set before jax is imported; child processes inherit it.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

from jax_mario.training.devices import reserve_acting_device  # noqa: E402

# As bin/train.py does: a second CPU device, so the overlapped loop acts beside the update.
reserve_acting_device()
