"""Where fresh evaluation episodes are lost: the death map of ``bin/evaluate.py --json`` results.

The training death map (jax_mario.analysis.diagnostics.death_map) shows where the episodes of
training end; an agent's figure is its fresh episodes (docs/evaluation.md's protocol), so this
map draws those: for each result, the x_pos where its lost episodes stopped (their furthest
x_pos: the episode ends at the first death, or at a stall, where Mario stands), in 32-px bins
under a strip of the level. Results side by side, such as one agent at epsilon 0.02 and under
sticky actions, show which walls the perturbation adds. Host-side: no JAX.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jax_mario.analysis.figures import pyplot
from jax_mario.storage.files import FileError

BIN = 32  # pixels of level a bar covers: two blocks


def read_result(path: Path) -> dict:
    """An evaluate.py --json result, its episodes included; FileError, one line, for anything else."""
    try:
        result = json.loads(Path(path).read_text())
        episodes = result["per_episode"]
        lost = [int(e["max_x_pos"]) for e in episodes if not e["flag_get"]]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise FileError(f"{path}: not an evaluate.py --json result with its episodes ({e})") from None
    return {**result, "lost_x": lost}


def label(path: Path, result: dict) -> str:
    """A result's line in the legend: the file, then what it played under and won."""
    sticky = result.get("sticky") or 0
    where = f"sticky {sticky}" if sticky else "no sticky"
    return (f"{Path(path).stem}: epsilon {result.get('epsilon')}, {where}, "
            f"won {100 * result['win_rate']:.0f} % of {result['episodes']}")


def loss_counts(results: list[dict], width: int) -> tuple[np.ndarray, np.ndarray]:
    """(bin edges, counts): each result's lost episodes in BIN-px bins over ``width`` pixels."""
    edges = np.arange(0, width + BIN, BIN)
    return edges, np.stack([np.histogram(r["lost_x"], edges)[0] for r in results])


def loss_map(paths: list[Path], out: Path, strip: np.ndarray | None = None) -> list[dict]:
    """Draw the results' lost episodes under the level ``strip`` (if any) to ``out``; per result, its
    label, lost count and the five bins that lost the most (bin's left x_pos, episodes)."""
    plt = pyplot()

    results = [read_result(p) for p in paths]
    width = max([strip.shape[1] if strip is not None else 0] + [max(r["lost_x"], default=0) + BIN for r in results])
    edges, counts = loss_counts(results, width)
    rows = len(results) + (strip is not None)
    fig, axes = plt.subplots(rows, 1, figsize=(14, 1.2 + 1.6 * rows), sharex=True, squeeze=False,
                             constrained_layout=True)
    axes = list(axes[:, 0])
    if strip is not None:
        axes.pop(0).imshow(strip, extent=(0, strip.shape[1], 0, strip.shape[0]), aspect="auto")
    summary = []
    for ax, path, result, row in zip(axes, paths, results, counts):
        name = label(path, result)
        ax.bar(edges[:-1], row, width=BIN, align="edge", color="tab:red")
        ax.set(ylabel="lost", xlim=(0, edges[-1]), title=name)
        top = np.argsort(-row, kind="stable")[:5]  # ties: the earlier wall first
        summary.append({"label": name, "lost": int(row.sum()), "episodes": int(result["episodes"]),
                        "most_lost_at": [(int(edges[i]), int(row[i])) for i in top if row[i]]})
    axes[-1].set(xlabel="x_pos where a lost episode stopped")
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return summary
