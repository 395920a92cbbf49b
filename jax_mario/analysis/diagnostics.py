"""Why does it (not) learn? Pictures of a run beyond the paper's Figure 1.

- :func:`death_map`: where along the level episodes end, over training, drawn under a
  strip of the level's screens;
- :func:`training_curves`: loss, mean |TD error|, mean Q, epsilon and max x_pos over agent steps;
- :func:`policy_trace`: along one played episode, each action's Q-value and the greedy
  policy's choice, from a trace written by ``bin/evaluate.py --trace``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from jax_mario.analysis.curves import trailing_mean
from jax_mario.analysis.episode_stats import restarted_mask
from jax_mario.analysis.figures import pyplot
from jax_mario.storage.rundir import read_config, read_episodes


def death_map(run_dir: Path, out: Path, strip: np.ndarray | None = None, bins: int = 20,
              until: int | None = None) -> dict:
    """Where episodes end (end_x_pos), in ``bins`` groups of episodes over training, under the level;
    with ``until``, only the episodes that ended by that agent step (a long run read at 300k, say).

    The heat map, the red and green bars and the summary's ``episodes``, ``flags`` and
    ``most_common_end_x`` are of the episodes from the level start; restarted episodes
    (frontier restarts) are drawn apart in light grey and counted in ``restarted_episodes``
    and ``restarted_flags``, since where they end says little about playing from the start.
    """
    plt = pyplot()
    ep = read_episodes(run_dir, until)
    all_end_x, restarted = np.asarray(ep["end_x_pos"]), restarted_mask(ep)
    all_flag = np.asarray(ep["flag_get"], bool)
    end_x, flag = all_end_x[~restarted], all_flag[~restarted]
    width = max(int(all_end_x.max(initial=0)) + 64, strip.shape[1] if strip is not None else 0)
    x_edges = np.arange(0, width + 32, 32)
    groups = np.array_split(np.arange(len(end_x)), min(bins, max(1, len(end_x))))
    heat = np.stack([np.histogram(end_x[g], x_edges)[0] / max(1, len(g)) for g in groups])

    rows = 3 if strip is not None else 2
    ratios = [1.2, 3, 1.2][-rows:]
    fig, axes = plt.subplots(rows, 1, figsize=(14, 2.2 * sum(ratios)), sharex=True,
                             gridspec_kw={"height_ratios": ratios}, constrained_layout=True)
    axes = list(axes)
    if strip is not None:
        axes[0].imshow(strip, extent=(0, strip.shape[1], 0, strip.shape[0]), aspect="auto")
        axes[0].set(yticks=[], title=f"{read_config(run_dir).variant}: where episodes end")
        axes.pop(0)
    last = groups[-1][-1] + 1 if len(groups[-1]) else 0
    axes[0].imshow(heat, aspect="auto", origin="lower", cmap="magma",
                   extent=(0, x_edges[-1], 0, last))
    axes[0].set(ylabel="episode from the level start",
                title=None if strip is not None else "where episodes end")
    axes[1].hist(end_x[~flag], x_edges, color="tab:red", label="from the start: died or stalled")
    if flag.any():
        axes[1].hist(end_x[flag], x_edges, color="tab:green", label="from the start: flag")
    if restarted.any():  # an outline over the bars: both stay readable where they overlap
        axes[1].hist(all_end_x[restarted], x_edges, histtype="step", color="darkgray", linewidth=1.5,
                     label=f"restarted from the archive ({int(restarted.sum())})")
    axes[1].set(xlabel="x_pos where the episode ended", ylabel="episodes", xlim=(0, x_edges[-1]))
    axes[1].legend()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    counts = np.histogram(end_x[~flag], x_edges)[0]
    top = np.argsort(counts)[::-1][:5]
    return {"episodes": len(end_x), "flags": int(flag.sum()),
            "restarted_episodes": int(restarted.sum()), "restarted_flags": int((all_flag & restarted).sum()),
            "most_common_end_x": [(int(x_edges[i]), int(counts[i])) for i in top if counts[i]]}


def training_curves(run_dir: Path, out: Path, window: int = 50, until: int | None = None) -> dict:
    """Loss, mean |TD error|, mean Q, epsilon and max x_pos against agent steps (moving averages).

    Returns each panel's column and the last point of its moving average (NaN for a column with
    no finite value, such as the loss before the first update)."""
    plt = pyplot()
    ep = read_episodes(run_dir, until)
    steps = np.asarray(ep["agent_steps"])
    panels = (("mean_loss", "Huber loss"), ("mean_abs_td", "mean |TD error|"), ("mean_q", "mean Q(s, a)"),
              ("max_x_pos", "max x_pos"), ("epsilon", "epsilon"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 11), sharex=True, constrained_layout=True)
    last = {}
    for ax, (column, label) in zip(axes, panels):
        y = np.asarray(ep[column], float)
        ok = np.isfinite(y)
        average = trailing_mean(y[ok], window)
        last[column] = float(average[-1]) if ok.any() else float("nan")
        if ok.any():
            ax.plot(steps[ok], y[ok], ".", ms=2, alpha=0.3, color="gray")
            ax.plot(steps[ok], average, color="tab:blue")
        ax.set(ylabel=label)
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{read_config(run_dir).variant}: training, moving average over {window} episodes")
    axes[-1].set(xlabel="agent steps")
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return last


def policy_trace(trace_csv: Path, out: Path) -> dict:
    """Q-values of every action along the first episode of a trace, and the actions taken."""
    plt = pyplot()
    with open(trace_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    names = [c[2:] for c in rows[0] if c.startswith("q_")]
    first = [r for r in rows if r["episode"] == rows[0]["episode"]]
    q = np.array([[float(r[f"q_{n}"]) for n in names] for r in first])
    steps = np.arange(len(first))
    actions = np.array([int(r["action"]) for r in rows])
    fig, (top, mid, bottom) = plt.subplots(3, 1, figsize=(12, 9), constrained_layout=True,
                                           gridspec_kw={"height_ratios": [3, 1, 1.5]})
    for i, n in enumerate(names):
        top.plot(steps, q[:, i], label=n)
    top.set(ylabel="Q(s, a)", title="Q-values along the first episode")
    top.legend(ncol=len(names), fontsize=8)
    mid.plot(steps, [int(r["x_pos"]) for r in first], color="black")
    mid.set(ylabel="x_pos", xlabel="agent step")
    share = np.bincount(actions, minlength=len(names)) / len(actions)
    bottom.bar(names, 100 * share)
    bottom.set(ylabel="% of steps", title=f"actions taken over {len(rows)} steps")
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return {"steps": len(rows), "action_share": dict(zip(names, share.round(3).tolist()))}
