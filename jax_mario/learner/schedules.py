"""Epsilon's schedules (paper section 3.7): functions of a step count, in plain Python.

The paper's code multiplies epsilon by 0.99 after every learning update, with a
floor of 0.02, so exploration is about gone after some 400 updates (two episodes):
``"paper"`` reproduces that; ``"linear"`` is the usual Atari DQN alternative.
Apart from the epsilon-greedy policy (jax_mario.learner.policy, JAX), so that the loop computes
epsilon without loading JAX.
"""

from __future__ import annotations

import functools
from typing import Callable

SCHEDULES = ("paper", "linear")  # jax_mario.config.SCHEDULES, which must match (tests/test_config.py)


def paper_epsilon(t: int, start: float = 1.0, end: float = 0.02, decay: float = 0.99) -> float:
    """epsilon = max(end, start * decay ** t), t counting learning updates (the paper's code)."""
    return max(end, start * decay**t)


def linear_epsilon(t: int, start: float = 1.0, end: float = 0.02, steps: int = 100_000) -> float:
    """From ``start`` to ``end`` linearly over ``steps`` steps, then ``end`` (Mnih et al. 2015)."""
    return end + (start - end) * max(0.0, 1.0 - t / steps)


def make_schedule(
    name: str, start: float = 1.0, end: float = 0.02, decay: float = 0.99, steps: int = 100_000
) -> Callable[[int], float]:
    """The named schedule as a function of the step."""
    if name == "paper":
        return functools.partial(paper_epsilon, start=start, end=end, decay=decay)
    if name == "linear":
        return functools.partial(linear_epsilon, start=start, end=end, steps=steps)
    raise ValueError(f"unknown epsilon schedule {name!r}: valid choices are {', '.join(map(repr, SCHEDULES))}")


def epsilon_at(name: str, schedule: Callable[[int], float], updates: int, steps: int) -> float:
    """Epsilon now: the paper's schedule counts learning updates, the linear one agent steps."""
    return schedule(updates if name == "paper" else steps)
