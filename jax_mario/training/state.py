"""The training loop's own state: counters and each environment's episode under way.

All of it is JSON (saved in every checkpoint's progress.json), so a resumed run can
rebuild each environment's episode by replaying its actions and continue bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

METRICS = ("loss", "q_mean", "td_abs")


@dataclass
class Episode:
    """One environment's episode under way."""

    actions: list = field(default_factory=list)
    reward: float = 0.0
    max_x: int = 0
    metrics: list = field(default_factory=list)  # [loss, q_mean, td_abs] of each update during it
    wall: float = 0.0  # training seconds when it began
    start_x_pos: int = 0  # where it began: the level start, or an archived cell (frontier restarts)
    restarted: bool = False  # began from the archive, not the level start: never counted as a win

    def take(self, action: int, reward: float, x_pos: int) -> None:
        self.actions.append(int(action))
        self.reward += float(reward)
        self.max_x = max(self.max_x, int(x_pos))


@dataclass
class Progress:
    """Everything the loop carries between steps, besides learner, replay and environments."""

    steps: int = 0  # agent steps of all environments together
    episodes: int = 0
    updates: int = 0
    wall: float = 0.0  # seconds of training before this process
    csv_rows: int = 0
    recent_rewards: list = field(default_factory=list)  # last 100 episodes
    recent_wins: list = field(default_factory=list)
    envs: list = field(default_factory=list)  # an Episode per environment
    restarts: dict = field(default_factory=dict)  # the frontier restarts' archive and draws, if any
    evaluations: dict = field(default_factory=dict)  # evaluation during training: rows, best, seconds

    @classmethod
    def from_dict(cls, values: dict) -> "Progress":
        """Progress from a checkpoint's JSON (also the single-environment layout of format 1)."""
        values = dict(values)
        if "envs" not in values:  # written before several environments: one episode at the top level
            values["envs"] = [{"actions": values.pop("actions"), "reward": values.pop("reward"),
                               "max_x": values.pop("max_x"), "metrics": values.pop("metrics"),
                               "wall": values.pop("episode_wall")}]
        values["envs"] = [Episode(**e) for e in values["envs"]]
        return cls(**values)


def metric_rows(metrics: list) -> list[list[float]]:
    """Per-call metric tuples (scalars, or K-stacked from a scan) as one host row per update."""
    import jax

    rows = []
    for m in jax.device_get(metrics):
        rows.extend(np.stack([np.atleast_1d(x) for x in m], axis=1).astype(float).tolist())
    return rows


def all_finite(rows: list[list[float]]) -> bool:
    return all(math.isfinite(x) for row in rows for x in row)


def episode_row(p: Progress, e: Episode, info: dict, epsilon: float, now: float) -> dict:
    """The episodes.csv row (rundir.CSV_COLUMNS) of a finished episode, numbered ``p.episodes``."""
    means = np.mean(e.metrics, axis=0) if e.metrics else [float("nan")] * len(METRICS)
    return {"episode": p.episodes, "agent_steps": p.steps, "wall_seconds": round(now, 3),
            "reward": e.reward, "max_x_pos": e.max_x, "end_x_pos": int(info["x_pos"]),
            "flag_get": int(bool(info["flag_get"])), "length": len(e.actions), "epsilon": epsilon,
            "mean_loss": float(means[0]), "mean_q": float(means[1]), "mean_abs_td": float(means[2]),
            "steps_per_s": round(len(e.actions) / max(now - e.wall, 1e-9), 2), "start_x_pos": e.start_x_pos,
            "restarted": int(e.restarted)}
