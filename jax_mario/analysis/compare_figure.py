"""Figure 1 over groups of runs: a line per group, the mean over its runs, with a 95 % bootstrap
band over runs (bin/compare.py --plot), captioned with the settings the runs share. Episodes from
the level start only, as every figure the project reports (jax_mario.analysis.episode_stats).
"""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path

from jax_mario.analysis.curves import band
from jax_mario.analysis.figures import pyplot
from jax_mario.config import Config
from jax_mario.presets import apply_preset
from jax_mario.storage.rundir import read_config, read_preset


def shared_settings(run_dirs: list, group_by: str) -> str:
    """The settings every run shares, as a figure says which settings made it: the preset, if
    one, and the config fields equal in every run that differ from its defaults (the paper's, or
    the preset's), leaving out the grouping field, the seed and the run directory."""
    configs = [read_config(d) for d in run_dirs]
    presets = {read_preset(d) for d in run_dirs}
    preset = presets.pop() if len(presets) == 1 else None
    base = Config(**apply_preset(preset, {}))
    fields = [f.name for f in dataclasses.fields(Config) if f.name not in {group_by, "seed", "run_dir"}]
    first = configs[0]
    shared = [f"{k}={getattr(first, k)}" for k in fields
              if all(getattr(c, k) == getattr(first, k) for c in configs) and getattr(first, k) != getattr(base, k)]
    return ", ".join(([f"preset {preset}"] if preset else []) + shared) or "the paper's settings"


def caption(window: int, settings: str, width: int = 160) -> str:
    """The figure's title: what the curves are, then the runs' shared settings in lines of at most
    ``width`` characters (runs against the paper's defaults can share a dozen, wider than the figure)."""
    head = f"Mean over runs, 95 % bootstrap band; window {window}; episodes from the level start only"
    return head + (f"\n{textwrap.fill(settings, width)}" if settings else "")


def plot_groups(curves: dict, out: Path, window: int, resamples: int = 10_000, seed: int = 0,
                settings: str = "") -> None:
    """Figure 1 with a confidence band per group (``curves``: name -> run_curves of each run) into
    ``out``, captioned with the ``settings`` the runs share."""
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    for name, runs in sorted(curves.items()):
        grid, kinds = band(runs, resamples, seed)
        for ax, (mean, low, high) in zip(axes, kinds):
            (line,) = ax.plot(grid, mean, label=f"{name} ({len(runs)} run{'s' if len(runs) > 1 else ''})")
            if len(runs) > 1:
                ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.2)
    axes[0].set(title=f"Reward, trailing mean over {window} episodes", xlabel="agent steps", ylabel="reward")
    axes[1].set(title=f"Wins over the last {window} episodes", xlabel="agent steps", ylabel="win %")
    fig.suptitle(caption(window, settings), fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    fig.savefig(out, dpi=120)
    plt.close(fig)
