"""Sticky actions in training (``--train-sticky P``), at the agent's step.

Machado et al. (2018, "Revisiting the Arcade Learning Environment", section 5.2) make a
deterministic emulator stochastic so that an agent cannot succeed by memorising one path: with
probability p the emulator repeats the previous action instead of the chosen one. Go-Explore
(Ecoffet et al. 2021) robustifies its found paths so. Here the repetition is drawn at each
agent step (its ``frame_skip`` frames at once), after the epsilon-greedy choice:

    executed_t = executed_{t-1}  with probability p (not at an episode's first step)
               = chosen_t        otherwise.

The environment steps ``executed``; the replay buffer keeps ``chosen``, so for the learner the
repetition is the environment's, and its Q-values are those of the stochastic game (the
fastest path's tight jumps cost what they risk). The episode's own record keeps ``executed``:
it is what a resumed run replays to rebuild the episode under way.

Every draw is a function of (seed, agent step) alone, as the epsilon-greedy draws are: no state
to checkpoint, and a resumed run draws what an unbroken one would. Host-side: no JAX.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

STREAM = 0x571C  # this generator's key beside the run's seed: apart from every other draw


def repeats(seed: int, step: int, n: int, p: float) -> np.ndarray:
    """Which of ``n`` environments repeat their previous action at agent step ``step``: a bool array."""
    return np.random.default_rng([seed, STREAM, step]).random(n) < p


def sticky(chosen: np.ndarray, previous: Sequence[int | None], p: float, seed: int, step: int) -> np.ndarray:
    """The actions the environments execute: ``chosen``, except that each environment with a
    ``previous`` action (None at its episode's first step) repeats it with probability ``p``."""
    chosen = np.asarray(chosen)
    if p == 0:
        return chosen
    repeat = repeats(seed, step, len(chosen), p)
    return np.array([prev if r and prev is not None else a for a, prev, r in zip(chosen.tolist(), previous, repeat)],
                    dtype=chosen.dtype)
