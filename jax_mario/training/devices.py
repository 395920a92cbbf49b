"""Where the learner and the actors compute: the overlapped loop acts on a device of its own.

XLA:CPU runs one device's computations in dispatch order, so an action asked for while an
update runs would wait for the whole update (measured: 35 ms); a second CPU device lets the
overlapped loop act beside it (3-5 ms).
"""

from __future__ import annotations

import jax


def reserve_acting_device() -> None:
    """Ask JAX for a second CPU device; call before any JAX operation, else this does nothing.

    XLA:CPU runs one device's computations in dispatch order, so an action asked for
    while an update runs would wait for it: the overlapped loop acts on the second device.
    """
    try:
        jax.config.update("jax_num_cpu_devices", 2)
    except RuntimeError:  # the backends have started: acting shares the learner's device
        pass


def acting_device(loop: str):
    """Where the actors' forward passes run: beside the learner's update when overlapped (the
    host CPU, or its second device on a CPU-only machine), on the learner's device when sequential."""
    if loop == "sequential":
        return jax.devices()[0]
    cpus = jax.devices("cpu")
    return cpus[1] if jax.default_backend() == "cpu" and len(cpus) > 1 else cpus[0]
