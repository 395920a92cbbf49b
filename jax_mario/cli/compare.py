"""``bin/compare.py DIR... [--group-by FIELD] [--metric M]``: statistics over groups of runs
(jax_mario.experiments.compare), as tables or one JSON object, and Figure 1 with a band per group."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jax_mario.analysis.compare_figure import plot_groups, shared_settings
from jax_mario.analysis.curves import run_curves
from jax_mario.analysis.episode_stats import by_steps, passed
from jax_mario.analysis.eval_stats import evals_score
from jax_mario.cli.common import Parser, fail
from jax_mario.experiments.compare import (
    COLUMNS,
    FORMATS,
    GROUP_FIELDS,
    METRICS,
    eval_score,
    find_runs,
    group_name,
    run_score,
    summarize,
    trained_steps,
)
from jax_mario.experiments.compare_tables import (
    format_report,
    passed_table,
    window_table,
)
from jax_mario.storage.files import FileError
from jax_mario.storage.rundir import read_episodes, read_evaluation, read_evaluations


def parse_positions(text: str) -> list[int]:
    """'300,720,1150' -> [300, 720, 1150]: x_pos values >= 0, increasing; ValueError otherwise."""
    try:
        xs = [int(t) for t in text.split(",")]
    except ValueError:
        xs = []
    if not xs or min(xs) < 0 or xs != sorted(set(xs)):
        raise ValueError(f"invalid --passed {text!r}: give increasing x_pos values >= 0, such as 300,720,1150")
    return xs


def score_run(run_dir: Path, episodes: dict, args) -> tuple[float, bool]:
    """One run's (score, censored) for ``args.metric``, from the file that metric reads; with
    ``args.until``, from its logs up to that agent step, censored there at the latest."""
    if args.metric.startswith("eval_"):
        return eval_score(read_evaluation(run_dir, args.eval_epsilon), args.metric)
    if not episodes["agent_steps"]:
        raise ValueError("no training episodes" + (f" ended by agent step {args.until}" if args.until else ""))
    steps = min(trained_steps(run_dir, episodes), args.until or np.inf)
    if args.metric.startswith("evals_") or args.metric == "first_greedy_clear":
        evals = read_evaluations(run_dir, args.until)
        if args.until and not evals["agent_steps"]:
            raise ValueError(f"no evaluation by agent step {args.until}")
        return evals_score(evals, args.metric, args.last, steps)
    return run_score(episodes, args.metric, args.window, steps)


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="compare.py", description="IQM with bootstrap confidence intervals and probability "
                    "of improvement over groups of runs (episodes from the level start only).")
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="run directories, or directories of them")
    parser.add_argument("--group-by", default="variant", choices=GROUP_FIELDS, metavar="FIELD",
                        help="a Config field or preset (default: variant)")
    parser.add_argument("--metric", default="win_rate", choices=METRICS)
    parser.add_argument("--window", type=int, default=100, help="last W episodes from the start (default 100)")
    parser.add_argument("--eval-epsilon", type=float, default=0.02,
                        help="the saved evaluation the eval_ metrics read (default 0.02, the paper's)")
    parser.add_argument("--last", type=int, default=5, metavar="K", help="the evals_ metrics: the last K "
                        "evaluations during training (default 5)")
    parser.add_argument("--every", type=int, metavar="STEPS", help="also the metric per window of STEPS agent "
                        "steps of training (win_rate or max_x; from-start episodes ending in it)")
    parser.add_argument("--passed", metavar="X1,X2,...", help="also the share of the last W from-start "
                        "episodes whose max x_pos went past each X (where the win rate is lost)")
    parser.add_argument("--until", type=int, metavar="STEPS", help="score the runs as if they had stopped at agent "
                        "step STEPS (runs of several lengths at one budget; not the eval_ metrics, made after training)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="FILE", help="Figure 1 with a bootstrap band per group (.png/.pdf/.svg)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    parser.add_argument("--resamples", type=int, default=10_000, help="bootstrap resamples (default 10000)")
    args = parser.parse_args(argv)
    if args.window < 1:
        parser.error("--window must be >= 1")
    if args.resamples < 1 or args.last < 1:
        parser.error("--resamples and --last must be >= 1")
    if args.until is not None and (args.until < 1 or args.metric.startswith("eval_")):
        parser.error("--until must be >= 1 and reads the logs of training: not the eval_ metrics (evaluate.json, "
                     "made after it); use evals_win_rate or evals_max_x")
    if args.every is not None and (args.every < 1 or args.metric not in COLUMNS):
        parser.error("--every must be >= 1 and needs --metric win_rate or max_x")
    try:
        xs = parse_positions(args.passed) if args.passed is not None else None
    except ValueError as e:
        parser.error(str(e))
    if args.plot and Path(args.plot).suffix.lower() not in FORMATS:
        parser.error(f"cannot write {args.plot}: valid formats are {', '.join(FORMATS)}")
    try:
        run_dirs = find_runs(args.dirs)
    except ValueError as e:
        parser.error(str(e))
    groups, curves, windows, shares = {}, {}, {}, {}
    for d in run_dirs:
        try:
            name, episodes = group_name(d, args.group_by), read_episodes(d, args.until)
            score = score_run(d, episodes, args)
        except FileError as e:
            return fail(str(e))
        except (ValueError, OSError) as e:
            return fail(f"{d}: {e}")
        groups.setdefault(name, []).append(score)
        curves.setdefault(name, []).append(run_curves(episodes, args.window))
        if args.every:
            windows.setdefault(name, []).append(by_steps(episodes, args.every, COLUMNS[args.metric]))
        if xs:
            shares.setdefault(name, []).append(passed(episodes, xs, args.window))
    report, table = summarize(groups, args.metric, args.window, args.resamples, args.seed), []
    if args.metric.startswith("eval_"):
        report["epsilon"] = args.eval_epsilon
    if args.metric.startswith("evals_"):
        report["last"] = args.last
    if args.until:
        report["until"] = args.until
    if args.every:
        report["windows"], table = window_table(windows, args.every, args.metric)
        table = [""] + table
    if xs:
        report["passed"], more = passed_table(shares, xs, args.window)
        table += [""] + more
    print(json.dumps(report) if args.json else "\n".join([format_report(report)] + table))
    if args.plot:
        plot_groups(curves, Path(args.plot), args.window, args.resamples, args.seed,
                    shared_settings(run_dirs, args.group_by))
    return 0
