"""The training progress bar: agent steps to ``--total-steps`` when one is set, else episodes.

A budget in agent steps is the one a run states most often (``bench.py learn``, the flag
preset, sweeps), and an episode count of 1,000,000,000 behind it would show a rate and a time
left of nothing real. With both budgets, the bar counts steps: if the episodes run out first,
the bar stops short and says so (closing it leaves the last figures standing).
"""

from __future__ import annotations

import sys
import time

import numpy as np
from tqdm import tqdm


def bar_unit(total_steps: int | None) -> str:
    """``"step"`` when the run has a step budget, else ``"ep"``."""
    return "step" if total_steps is not None else "ep"


def postfix(steps_per_s: float, episodes: int, steps: int, recent_rewards: list, recent_wins: list,
            epsilon: float, evaluation: dict | None = None) -> dict:
    """The figures beside the bar: the agent steps per second since the last refresh, the count the
    bar does not show, the reward and win rate of the last 100 from-start episodes, epsilon, and the
    latest evaluation during training, if any (its win rate, and its greedy episode's max x_pos)."""
    figures = {"sps": f"{steps_per_s:.0f}", "ep": episodes, "steps": steps,
               "R100": f"{np.mean(recent_rewards or [np.nan]):.0f}",
               "win100": f"{100 * np.mean(recent_wins or [np.nan]):.0f}%", "eps": f"{epsilon:.3f}"}
    if evaluation:
        figures["eval"] = f"{100 * evaluation['win_rate']:.0f}%/x{evaluation['greedy_max_x']}"
    return figures


class ProgressBar:
    """tqdm over agent steps or episodes (see the module docstring); refreshed when an episode ends."""

    def __init__(self, total_steps: int | None, episodes: int, p, enabled: bool):
        self.unit = bar_unit(total_steps)
        total, initial = (total_steps, p.steps) if self.unit == "step" else (episodes, p.episodes)
        self.bar = tqdm(total=total, initial=initial, unit=self.unit, disable=not enabled, dynamic_ncols=True,
                        file=sys.stderr, unit_scale=self.unit == "step")
        self.last = (time.perf_counter(), p.steps, p.episodes)

    def update(self, p, epsilon: float, evaluation: dict | None = None) -> None:
        """Move the bar to where the loop's Progress ``p`` is, once per finished episode; ``evaluation``
        is the latest evaluation during training's row, if any."""
        t, steps, episodes = self.last
        if p.episodes == episodes:
            return
        now = time.perf_counter()
        self.bar.update(p.steps - steps if self.unit == "step" else p.episodes - episodes)
        figures = postfix((p.steps - steps) / max(now - t, 1e-9), p.episodes, p.steps, p.recent_rewards,
                          p.recent_wins, epsilon, evaluation)
        figures.pop("steps" if self.unit == "step" else "ep")
        self.bar.set_postfix(figures)
        self.last = (now, p.steps, p.episodes)

    def close(self, p=None) -> None:
        """Show where the loop stopped (mid-episode too), then leave the bar standing."""
        if p is not None:
            self.bar.update((p.steps if self.unit == "step" else p.episodes) - self.bar.n)
        self.bar.close()
