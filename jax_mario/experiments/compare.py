"""Statistics over training runs, behind ``bin/compare.py`` (jax_mario.cli.compare).

Each run gets one score, from its training episodes that began at the level start only
(restarted == 0, see jax_mario.analysis.episode_stats), or, for the eval_ metrics, from its evaluation
after training (evaluate.json, written by ``bin/evaluate.py RUN_DIR --save``), or, for the
evals_ metrics and first_greedy_clear, from its evaluations during training (evaluations.csv,
``--eval-every``, see jax_mario.analysis.eval_stats); runs are
grouped by a Config field (or the preset) and each group is summarised as rliable does
(Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice"): the interquartile
mean (IQM) with a 95 % percentile bootstrap confidence interval, and the probability of
improvement of each group over each other one.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from scipy import stats

from jax_mario.analysis.episode_stats import first_flag, from_start
from jax_mario.config import Config
from jax_mario.experiments.compare_tables import (
    FIRSTS,
)
from jax_mario.storage.rundir import (
    checkpoint_meta,
    read_config,
    read_preset,
)

METRICS = ("win_rate", "max_x", "first_flag", "eval_win_rate", "eval_max_x", "evals_win_rate", "evals_max_x",
           "first_greedy_clear")
COLUMNS = {"win_rate": "flag_get", "max_x": "max_x_pos"}  # the episodes.csv column each training metric reads
GROUP_FIELDS = tuple(f.name for f in dataclasses.fields(Config)) + ("preset",)
FORMATS = (".png", ".pdf", ".svg")


def find_runs(paths: list) -> list[Path]:
    """The run directories (those holding config.json) among ``paths`` and their immediate
    subdirectories, without repeats, sorted by name. Raises ValueError for a path that is neither
    a run directory nor a directory holding any."""
    runs = {}
    for p in map(Path, paths):
        if not p.is_dir():
            raise ValueError(f"{p}: no such directory")
        found = [p] if (p / "config.json").is_file() else \
            [d for d in p.iterdir() if d.is_dir() and (d / "config.json").is_file()]
        if not found:
            raise ValueError(f"{p}: neither a run directory (no config.json) nor an experiment directory "
                             "with run directories in it: no runs found")
        runs.update({d.resolve(): d for d in found})
    return sorted(runs.values(), key=lambda d: (d.name, str(d)))


def group_name(run_dir: Path, field: str) -> str:
    """str() of the run's Config ``field``, or config.json's top-level ``preset`` key ("no preset" if None)."""
    if field == "preset":
        preset = read_preset(run_dir)
        return "no preset" if preset is None else preset
    return str(getattr(read_config(run_dir), field))


def trained_steps(run_dir: Path, episodes: dict) -> int:
    """The agent steps a run trained: its newest checkpoint's; without a checkpoint (a run's logs
    kept apart, as in results/) its budget, --total-steps, or its last row's if that is further
    (a run continued past the budget in config.json, which keeps the first); without a budget,
    its last row's.

    Not the last row's alone: the steps after the last episode that ended count too, and runs of
    one budget must be censored at one value, or a censored pair would not tie."""
    meta = checkpoint_meta(run_dir)
    if meta is not None:
        return int(meta["step"])
    total, last = read_config(run_dir).total_steps, int(episodes["agent_steps"][-1])
    return last if total is None else max(int(total), last)


def run_score(episodes: dict, metric: str, window: int, steps: int | None = None) -> tuple[float, bool]:
    """(score, censored) of one run, from its episodes from the level start only.

    win_rate: the share of flags among the last ``window`` of them (all, if fewer); max_x: the
    mean max_x_pos over those; first_flag: the agent steps of the first flag from the start, or,
    without one, the run's trained agent ``steps`` (:func:`trained_steps`; default its last row's)
    and censored = True. Raises ValueError when the run has no episode from the level start.
    """
    start = from_start(episodes)
    if not start["episode"]:
        raise ValueError("no episodes from the level start")
    if metric == "first_flag":
        hit = first_flag(episodes)
        if hit:
            return float(hit["agent_steps"]), False
        return float(episodes["agent_steps"][-1] if steps is None else steps), True
    column = COLUMNS[metric]
    last = np.asarray(start[column][-window:], float)
    return float((last != 0).mean() if metric == "win_rate" else last.mean()), False


def eval_score(evaluation: dict, metric: str) -> tuple[float, bool]:
    """(score, False) of one run from its saved evaluation (rundir.read_evaluation): eval_win_rate
    its win rate, eval_max_x its mean max x_pos over the evaluation episodes."""
    return float(evaluation["win_rate" if metric == "eval_win_rate" else "mean_max_x_pos"]), False


def iqm(scores) -> float:
    """Interquartile mean: the mean of the middle 50 % (scipy.stats.trim_mean(scores, 0.25), as rliable)."""
    return float(stats.trim_mean(np.asarray(scores, float), 0.25))


def iqm_ci(scores, resamples: int = 10_000, seed: int = 0) -> tuple[float, float]:
    """95 % percentile bootstrap confidence interval of the IQM over runs.

    One task (1-1), so rliable's stratified bootstrap is the plain bootstrap over the runs of the
    group, with np.random.default_rng(seed): the same arguments give the same interval. A group of
    one run, or whose scores are all equal, has the degenerate interval [iqm, iqm] (no bootstrap:
    scipy warns or fails on degenerate data).
    """
    scores = np.asarray(scores, float)
    value = iqm(scores)
    if len(scores) < 2 or np.all(scores == scores[0]):
        return value, value
    ci = stats.bootstrap((scores,), lambda s, axis: stats.trim_mean(s, 0.25, axis=axis), confidence_level=0.95,
                         n_resamples=resamples, method="percentile", rng=np.random.default_rng(seed))
    return float(ci.confidence_interval.low), float(ci.confidence_interval.high)


def improvement(x, y, lower_is_better: bool = False) -> float:
    """Probability of improvement of X over Y: P(X > Y) + 0.5 P(X = Y) over all pairs of runs
    (the Mann-Whitney U statistic over len(x) * len(y)); with ``lower_is_better``, P(X < Y) + 0.5 P(X = Y)."""
    a, b = (y, x) if lower_is_better else (x, y)
    return float(stats.mannwhitneyu(a, b, method="asymptotic").statistic / (len(x) * len(y)))


def summarize(groups: dict, metric: str, window: int, resamples: int = 10_000, seed: int = 0) -> dict:
    """The report from ``groups``: name -> list of (score, censored) sorted by run.

    Per group: runs, scores, mean, iqm, ci and censored (0 unless first_flag); "improvement" holds
    "X>Y" for every ordered pair of groups (for first_flag fewer steps is better)."""
    out = {"metric": metric, "window": window, "groups": {}, "improvement": {}}
    for name, runs in sorted(groups.items()):
        scores = [s for s, _ in runs]
        out["groups"][name] = {"runs": len(scores), "scores": scores, "mean": float(np.mean(scores)),
                               "iqm": iqm(scores), "ci": list(iqm_ci(scores, resamples, seed)),
                               "censored": sum(c for _, c in runs)}
    for x in out["groups"]:
        for y in out["groups"]:
            if x != y:
                out["improvement"][f"{x}>{y}"] = improvement(
                    out["groups"][x]["scores"], out["groups"][y]["scores"], metric in FIRSTS)
    return out
