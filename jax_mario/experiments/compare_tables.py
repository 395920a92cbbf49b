"""The Markdown tables bin/compare.py prints (jax_mario.experiments.compare computes what they show)."""

from __future__ import annotations

import numpy as np

FIRSTS = ("first_flag", "first_greedy_clear")  # times to an event, censored without one: fewer steps are better


def _fmt(value: float, metric: str) -> str:
    return f"{value:.3f}" if metric.endswith("win_rate") else f"{value:.1f}" if metric.endswith("max_x") \
        else f"{value:,.0f}"


def _title(report: dict) -> str:
    metric = report["metric"]
    if metric == "first_flag":
        return f"{metric}: agent steps to the first flag (censored: no flag, counted at the steps the run trained)"
    if metric == "first_greedy_clear":
        return (f"{metric}: agent steps to the first evaluation whose greedy episode reached the flag (censored: "
                "none did, counted at the steps the run trained)")
    if metric.startswith("evals_"):
        return f"{metric}: mean over the last {report['last']} evaluations during training (evaluations.csv)"
    if metric.startswith("eval_"):
        return f"{metric}: evaluation after training at epsilon {report['epsilon']:g} (evaluate.json)"
    return f"{metric} over the last {report['window']} training episodes"


def format_report(report: dict) -> str:
    """The report as a title line, a Markdown table and a line "P(X > Y) = p" per ordered pair."""
    metric, flag = report["metric"], report["metric"] in FIRSTS
    until = f"; the runs read to agent step {report['until']:,}" if report.get("until") else ""
    lines = [f"{_title(report)}; episodes from the level start only{until}", "",
             "| group | runs | mean | IQM | 95 % CI |" + (" censored |" if flag else "") + " scores |",
             "|---|---:|---:|---:|---|" + ("---:|" if flag else "") + "---|"]
    for name, g in report["groups"].items():
        f = lambda v: _fmt(v, metric)  # noqa: E731
        lines.append(f"| {name} | {g['runs']} | {f(g['mean'])} | {f(g['iqm'])} | [{f(g['ci'][0])}, {f(g['ci'][1])}] |"
                     + (f" {g['censored']} |" if flag else "") + f" {', '.join(map(f, g['scores']))} |")
    lines.append("")
    lines += [f"P({k.replace('>', ' > ', 1)}) = {p:.2f}" for k, p in report["improvement"].items()]
    return "\n".join(lines)


def passed_table(shares: dict, xs: list, window: int) -> tuple[dict, list[str]]:
    """Per group (``shares``: name -> episode_stats.passed of each run) the mean over its runs of
    the share past each x_pos of ``xs``; and those as a Markdown table."""
    means = {name: np.mean(runs, axis=0).tolist() for name, runs in sorted(shares.items())}
    lines = [f"share of the last {window} from-start training episodes past each x_pos, mean over each "
             "group's runs", "", "| group |" + "".join(f" past {x:,} |" for x in xs), "|---|" + "---:|" * len(xs)]
    lines += [f"| {name} |" + "".join(f" {v:.2f} |" for v in m) for name, m in means.items()]
    return {"window": window, "x_pos": list(xs), "groups": means}, lines


def window_table(windows: dict, every: int, metric: str) -> tuple[dict, list[str]]:
    """Per group (``windows``: name -> by_steps of each run) the mean over its runs of each window of
    ``every`` agent steps, up to its shortest run's last window; and those as a Markdown table."""
    means = {}
    for name, runs in sorted(windows.items()):
        y = np.stack([r[:min(map(len, runs))] for r in runs])
        held = ~np.isnan(y)  # a window no run of the group ended an episode in is None, "-" in the table
        means[name] = [float(np.nansum(col) / n) if n else None for col, n in zip(y.T, held.sum(0))]
    width = max(map(len, means.values()))
    lines = [f"{metric} per {every:,} agent steps, mean over each group's runs", "",
             "| group |" + "".join(f" to {(k + 1) * every:,} |" for k in range(width)), "|---|" + "---:|" * width]
    cell = lambda v: "-" if v is None else _fmt(v, metric)  # noqa: E731
    lines += [f"| {name} |" + "".join(f" {cell(v)} |" for v in m) + " |" * (width - len(m))
              for name, m in means.items()]
    return {"every": every, "groups": means}, lines
