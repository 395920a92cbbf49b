"""Test-session setup shared by every test module."""

from jax_mario.train import reserve_acting_device

# As bin/train.py does: a second CPU device, so the overlapped loop acts beside the update.
reserve_acting_device()
