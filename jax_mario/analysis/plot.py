"""The paper's Figure 1 from runs' episodes.csv, and the evaluation curve from their evaluations.csv.

Left: the episode reward as a moving average over ``window`` episodes (the paper: 500).
Right: the percentage of episodes that reached the flag over the last ``window``.
One line a run, labelled by variant; several runs of one variant (seeds) are drawn
as their mean with a band from the lowest to the highest run.

Both panels count only episodes that began at the level start: an episode restarted
from an archived state further in (``--restarts frontier``) is left out before the
moving averages, so its flag is never a win (see jax_mario.analysis.episode_stats).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from jax_mario.analysis.curves import band, trailing_mean
from jax_mario.analysis.episode_stats import from_start, restarted_mask
from jax_mario.analysis.figures import pyplot
from jax_mario.storage.rundir import read_config, read_episodes, read_evaluations


def figure1(run_dirs: list[Path], out: Path, window: int = 500, until: int | None = None) -> dict:
    """Draw Figure 1 for ``run_dirs`` into ``out`` (PNG, PDF or SVG); return the plotted curves.

    Per variant: ``episodes`` (from the level start, of the shortest run), ``runs``, the
    ``reward`` and ``win_percent`` curves, and ``restarted_left_out``, the restarted
    episodes of all its runs that were not counted.
    """
    plt = pyplot()

    groups: dict[str, list[dict]] = defaultdict(list)
    left_out: dict[str, int] = defaultdict(int)
    for d in run_dirs:
        episodes, variant = read_episodes(d, until), read_config(d).variant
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


PAPER_DDQN_WIN_PERCENT = 50  # section 5: its DDQN beat 1-1 about one time in two after 10,000 episodes


def evaluation_curves(run_dirs: list[Path], out: Path, resamples: int = 10_000, seed: int = 0,
                      until: int | None = None) -> dict:
    """The evaluation curve (evaluations.csv, --eval-every) into ``out``: the win rate at the
    evaluation's epsilon and the mean max x_pos against agent steps, greedy clears marked; a line
    per variant, several runs as their mean with a 95 % bootstrap band (curves.band). Beside
    it the paper's DDQN figure, about 50 % wins at epsilon 0.02 after 10,000 episodes (section 5).
    Returns per variant: runs, agent steps, the mean curves and the greedy clears."""
    plt = pyplot()


    groups: dict[str, list] = defaultdict(list)
    epsilons, mario = set(), True
    for d in run_dirs:
        config, evals = read_config(d), read_evaluations(d, until)
        epsilons.add(config.eval_epsilon)
        mario = mario and config.env == "mario"
        steps = np.asarray(evals["agent_steps"], float)
        groups[config.variant].append((steps, 100 * np.asarray(evals["win_rate"], float),
                                       np.asarray(evals["mean_max_x"], float),
                                       steps[np.asarray(evals["greedy_flag"], float) != 0]))
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    curves = {}
    for variant, runs in sorted(groups.items()):
        if min(len(r[0]) for r in runs) == 0:
            continue
        grid, kinds = band([r[:3] for r in runs], resamples, seed)
        label = variant if len(runs) == 1 else f"{variant} (mean of {len(runs)} runs, 95 % bootstrap band)"
        for ax, (mean, low, high) in zip((left, right), kinds):
            (line,) = ax.plot(grid, mean, label=label)
            if len(runs) > 1:
                ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.2)
        clears = np.sort(np.concatenate([r[3] for r in runs]))
        if len(clears):
            left.plot(clears, np.full(len(clears), 102), "v", color=line.get_color(), ms=4,
                      label=f"{variant}: greedy episode at the flag")
        curves[variant] = {"runs": len(runs), "agent_steps": grid, "win_percent": kinds[0][0],
                           "mean_max_x": kinds[1][0], "greedy_clears": clears}
    left.axhline(PAPER_DDQN_WIN_PERCENT, color="gray", ls=":", label="paper's DDQN after 10,000 episodes (~50 %)")
    eps = ", ".join(f"{e:g}" for e in sorted(epsilons))
    left.set(title=f"Win rate of the evaluations at epsilon {eps}", xlabel="agent steps", ylabel="win %",
             ylim=(-2, 106))
    right.set(title="Mean max x_pos of the evaluations" + (" (the flag of 1-1: ~3,160)" if mario else ""),
              xlabel="agent steps", ylabel="x_pos")
    fig.suptitle("Evaluation during training, from the level start, on environments of its own", fontsize=10)
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return curves
