"""The paper's Figure 1 from runs' episodes.csv.

Left: the episode reward as a moving average over ``window`` episodes (the paper: 500).
Right: the percentage of episodes that reached the flag over the last ``window``.
One line a run, labelled by variant; several runs of one variant (seeds) are drawn
as their mean with a band from the lowest to the highest run.

Both panels count only episodes that began at the level start: an episode restarted
from an archived state further in (``--restarts frontier``) is left out before the
moving averages, so its flag is never a win (see jax_mario.episode_stats).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from jax_mario.episode_stats import from_start, restarted_mask
from jax_mario.rundir import read_config, read_episodes


def trailing_mean(x, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each point (fewer at the start)."""
    x = np.asarray(x, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


def figure1(run_dirs: list[Path], out: Path, window: int = 500) -> dict:
    """Draw Figure 1 for ``run_dirs`` into ``out`` (PNG, PDF or SVG); return the plotted curves.

    Per variant: ``episodes`` (from the level start, of the shortest run), ``runs``, the
    ``reward`` and ``win_percent`` curves, and ``restarted_left_out``, the restarted
    episodes of all its runs that were not counted.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[dict]] = defaultdict(list)
    left_out: dict[str, int] = defaultdict(int)
    for d in run_dirs:
        episodes, variant = read_episodes(d), read_config(d).variant
        left_out[variant] += int(restarted_mask(episodes).sum())
        groups[variant].append(from_start(episodes))
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    curves = {}
    for variant, runs in sorted(groups.items()):
        n = min(len(r["episode"]) for r in runs)
        if n == 0:
            continue
        reward = np.stack([trailing_mean(r["reward"][:n], window) for r in runs])
        wins = np.stack([100 * trailing_mean(r["flag_get"][:n], window) for r in runs])
        episodes = np.arange(1, n + 1)
        label = variant if len(runs) == 1 else f"{variant} (mean of {len(runs)} runs)"
        for ax, y in ((left, reward), (right, wins)):
            (line,) = ax.plot(episodes, y.mean(0), label=label)
            if len(runs) > 1:
                ax.fill_between(episodes, y.min(0), y.max(0), color=line.get_color(), alpha=0.2)
        curves[variant] = {"episodes": n, "runs": len(runs), "reward": reward.mean(0), "win_percent": wins.mean(0),
                           "restarted_left_out": left_out[variant]}
    xlabel = "episode (episodes from the level start only)"
    left.set(title=f"Average reward over {window} episodes", xlabel=xlabel, ylabel="reward")
    right.set(title=f"Wins over the last {window} episodes", xlabel=xlabel, ylabel="win %")
    skipped = sum(left_out.values())
    if skipped:
        fig.suptitle(f"{skipped:,} episodes restarted from an archived state are left out", fontsize=9)
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return curves
