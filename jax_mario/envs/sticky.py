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

With ``--train-sticky-at frame`` the repetition is Machado et al.'s own, at every emulator frame,
the protocol the evaluations play (``MarioEnv(sticky=p)``): each frame, with probability p, the
previous frame's buttons repeat. Within one agent step that is only a delay of the new action's
onset (once a frame takes the new buttons, repeating them changes nothing), so the step executed
is the pair (action, frames delayed), the delay k drawn with P(k) = p^k (1 - p) for k < frame_skip
and p^frame_skip for the whole step. The pair travels packed in one int, ``action + n * delay``
(:func:`pack`), so that every path (an episode's record, the frontier archive's) stays a list of
ints that the actors replay exactly (jax_mario.envs.actors).

Every draw is a function of (seed, agent step) alone, as the epsilon-greedy draws are: no state
to checkpoint, and a resumed run draws what an unbroken one would. Host-side: no JAX.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

STREAM = 0x571C  # this generator's key beside the run's seed: apart from every other draw
FRAME_STREAM = 0x571D  # the per-frame draws' key (--train-sticky-at frame)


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


def delays(seed: int, step: int, n: int, p: float, frames: int) -> np.ndarray:
    """Frames each of ``n`` environments' new action waits at agent step ``step`` (0..frames): the
    number of leading per-frame repeats among ``frames`` draws of probability ``p``."""
    repeat = np.random.default_rng([seed, FRAME_STREAM, step]).random((n, frames)) < p
    return np.where(repeat.all(axis=1), frames, repeat.argmin(axis=1))


def pack(action, delay, num_actions: int):
    """One int for an executed step: ``action`` with its onset delayed ``delay`` frames."""
    return action + num_actions * delay


def unpack(code: int, num_actions: int) -> tuple[int, int]:
    """``(action, delay)`` of a packed executed step (:func:`pack`); a plain action has delay 0."""
    return code % num_actions, code // num_actions


def executed(chosen: np.ndarray, previous: Sequence[int | None], p: float, at: str, seed: int, step: int,
             num_actions: int, frame_skip: int) -> np.ndarray:
    """What the environments execute under sticky training at ``at`` (``"step"``: :func:`sticky`;
    ``"frame"``: the chosen actions packed with their per-frame delays)."""
    if p == 0:
        return np.asarray(chosen)
    if at == "step":
        return sticky(chosen, previous, p, seed, step)
    chosen = np.asarray(chosen)
    return pack(chosen, delays(seed, step, len(chosen), p, frame_skip).astype(chosen.dtype), num_actions)
