"""Statistics of a run's evaluations.csv (evaluation during training, jax_mario.training.evaluation).

What a user asks first, "how long until it clears 1-1?", read from the evaluation curve rather
than from training episodes: the first evaluation whose greedy episode reached the flag, the
first whose win rate at epsilon 0.02 reached a level (the paper's DDQN: about 50 %, section 5),
and the mean of the last few evaluations, which one lucky snapshot does not make. The functions
take the columns :func:`jax_mario.storage.rundir.read_evaluations` returns; no JAX here.
"""

from __future__ import annotations

import numpy as np


def when(evals: dict, i: int) -> dict:
    """Row ``i``'s place in training: agent steps, training episodes and wall minutes."""
    return {"agent_steps": int(evals["agent_steps"][i]), "episodes": int(evals["episodes"][i]),
            "minutes": round(float(evals["wall_seconds"][i]) / 60, 2)}


def first_where(evals: dict, column: str, threshold: float) -> dict | None:
    """The first evaluation whose ``column`` is at or above ``threshold`` (:func:`when`); None if none is."""
    hits = np.flatnonzero(np.asarray(evals[column], float) >= threshold)
    return when(evals, int(hits[0])) if len(hits) else None


def first_greedy_clear(evals: dict) -> dict | None:
    """The first evaluation whose greedy episode (epsilon 0) reached the flag from the level start."""
    return first_where(evals, "greedy_flag", 1)


def last_mean(evals: dict, column: str, k: int = 5) -> float | None:
    """The mean of ``column`` over the last ``k`` evaluations (all of them, if fewer); None for none."""
    values = np.asarray(evals[column][-k:], float)
    return float(values.mean()) if len(values) else None


def crossings(evals: dict, thresholds=(0.1, 0.25, 0.5), column: str = "win_rate") -> dict:
    """For each threshold, the first evaluation at or above it (or None): where the curve crossed it."""
    return {f"{t:g}": first_where(evals, column, t) for t in thresholds}


def eval_share(evals: dict, train_wall: float) -> float | None:
    """The evaluations' share of the run's wall time (which includes them); None without a wall time."""
    return float(np.sum(evals["eval_seconds"])) / train_wall if train_wall > 0 else None


def summary(evals: dict, train_wall: float, k: int = 5) -> dict:
    """A run's evaluation curve in a few figures (bench.py learn reports them per seed)."""
    return {
        "evaluations": len(evals["agent_steps"]),
        "first_greedy_clear": first_greedy_clear(evals),
        "first_win_rate_50": first_where(evals, "win_rate", 0.5),
        "crossings": crossings(evals),
        f"last{k}_win_rate": last_mean(evals, "win_rate", k),
        f"last{k}_mean_max_x": last_mean(evals, "mean_max_x", k),
        "greedy_flags": int(np.sum(np.asarray(evals["greedy_flag"], float) != 0)),
        "eval_seconds": float(np.sum(evals["eval_seconds"])),
        "eval_share": eval_share(evals, train_wall),
    }


def evals_score(evals: dict, metric: str, k: int, steps: int) -> tuple[float, bool]:
    """(score, censored) of one run for bin/compare.py: evals_win_rate and evals_max_x, the mean win
    rate or mean max x_pos of its last ``k`` evaluations; first_greedy_clear, the agent steps of the
    first greedy clear, or, without one, the run's trained agent ``steps`` and censored = True.
    ValueError for a run without evaluations."""
    if not evals["agent_steps"]:
        raise ValueError("no evaluations in evaluations.csv")
    if metric == "first_greedy_clear":
        hit = first_greedy_clear(evals)
        return (float(hit["agent_steps"]), False) if hit else (float(steps), True)
    return last_mean(evals, "win_rate" if metric == "evals_win_rate" else "mean_max_x", k), False
