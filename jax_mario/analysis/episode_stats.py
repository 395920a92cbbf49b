"""Statistics of a run's episodes.csv that keep the bookkeeping honest.

With frontier restarts (``--restarts frontier``) some episodes begin from an archived
state further into the level (``restarted`` = 1). They help learning but prove nothing
about playing the level: every win rate and first flag the project reports counts only
episodes that began at the level start (``restarted`` = 0). Logs written before restarts
existed read as all from the start (rundir.read_episodes fills the column with 0).

The functions take the columns :func:`jax_mario.storage.rundir.read_episodes` returns.
"""

from __future__ import annotations

import numpy as np


def restarted_mask(episodes: dict) -> np.ndarray:
    """True for each episode that began from the archive rather than the level start."""
    return np.asarray(episodes["restarted"], float) != 0


def select(episodes: dict, keep) -> dict:
    """The same columns, only the rows where ``keep`` (a boolean sequence) is true."""
    keep = np.asarray(keep, bool)
    return {column: [v for v, k in zip(values, keep) if k] for column, values in episodes.items()}


def from_start(episodes: dict) -> dict:
    """Only the episodes that began at the level start."""
    return select(episodes, ~restarted_mask(episodes))


def flag_counts(episodes: dict) -> tuple[int, int]:
    """(flags of episodes from the level start, flags of restarted episodes); only the first are wins."""
    flag = np.asarray(episodes["flag_get"], float) != 0
    restarted = restarted_mask(episodes)
    return int((flag & ~restarted).sum()), int((flag & restarted).sum())


def first_flag(episodes: dict) -> dict | None:
    """The first episode from the level start that reached the flag: its agent steps (at its end),
    episode number and training wall seconds; None if there is none. Restarted flags do not count."""
    flag = np.asarray(episodes["flag_get"], float) != 0
    hits = np.flatnonzero(flag & ~restarted_mask(episodes))
    if len(hits) == 0:
        return None
    i = int(hits[0])
    return {"agent_steps": int(episodes["agent_steps"][i]), "episode": int(episodes["episode"][i]),
            "wall_seconds": float(episodes["wall_seconds"][i])}


def by_steps(episodes: dict, every: int, column: str = "max_x_pos") -> np.ndarray:
    """The mean of ``column`` over the episodes from the level start whose end falls in each window
    of ``every`` agent steps, (k every, (k + 1) every] for k = 0 .. up to the last episode's; for
    ``flag_get`` the share of flags. NaN for a window no such episode ended in."""
    start = from_start(episodes)
    steps = np.asarray(start["agent_steps"], np.int64)
    values = np.asarray(start[column], float)
    if column == "flag_get":
        values = (values != 0).astype(float)
    if len(steps) == 0:
        return np.zeros(0)
    window = (steps - 1) // every
    sums = np.bincount(window, values)
    counts = np.bincount(window)
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def passed(episodes: dict, xs, window: int) -> np.ndarray:
    """For each x_pos in ``xs``, the share of the last ``window`` episodes from the level start
    whose max x_pos went past it (all of them, if fewer): a survival curve over the level, whose
    drops are the walls where the win rate is lost."""
    start = from_start(episodes)
    last = np.asarray(start["max_x_pos"][-window:], float)
    if len(last) == 0:
        raise ValueError("no episodes from the level start")
    return (last[None, :] > np.asarray(xs, float)[:, None]).mean(axis=1)
