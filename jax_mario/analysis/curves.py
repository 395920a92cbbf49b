"""The curves the figures draw, as numbers: trailing means, Figure 1's per-run curves, and a group's
mean with its 95 % bootstrap band over runs. Apart from the drawing (plot.py, compare_figure.py), so
that both figures share them and neither imports the other.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from jax_mario.analysis.episode_stats import from_start

GRID_POINTS = 200


def trailing_mean(x, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each point (fewer at the start)."""
    x = np.asarray(x, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


def run_curves(episodes: dict, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(agent steps, reward as a trailing mean over ``window``, win % over the last ``window``),
    one point per episode from the level start."""
    start = from_start(episodes)
    wins = (np.asarray(start["flag_get"], float) != 0).astype(float)
    return (np.asarray(start["agent_steps"], float), trailing_mean(start["reward"], window),
            100 * trailing_mean(wins, window))


def band(curves: list, resamples: int = 10_000, seed: int = 0) -> tuple:
    """(grid, [(mean, low, high)] per curve kind) for one group's ``curves`` (run_curves of each run):
    each interpolated onto a common grid of agent steps up to the shortest run; the line is the mean
    over runs, the band a 95 % percentile bootstrap over runs of that mean (scipy.stats.bootstrap
    along the runs axis); low = high = mean for a group of one run."""
    lo, hi = max(c[0][0] for c in curves), min(c[0][-1] for c in curves)
    grid = np.linspace(lo, hi, GRID_POINTS) if lo < hi else np.array([hi])
    out = []
    for k in (1, 2):
        y = np.stack([np.interp(grid, c[0], c[k]) for c in curves])
        mean = y.mean(0)
        if len(curves) < 2:
            out.append((mean, mean, mean))
            continue
        ci = stats.bootstrap((y,), np.mean, axis=0, vectorized=True, confidence_level=0.95, n_resamples=resamples,
                             method="percentile", rng=np.random.default_rng(seed), batch=1000)
        out.append((mean, ci.confidence_interval.low, ci.confidence_interval.high))
    return grid, out
