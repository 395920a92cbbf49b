"""The learning benchmark: train on 1-1 for one or more seeds, then each trained policy against random.

``python bin/bench.py learn`` (see jax_mario.bench for the CLI). Without ``--preset`` the
settings it changes from the paper's are :data:`LEARN_SETTINGS` (each a train.py flag);
with one, the preset's (jax_mario.presets). Every seed's run has its own directory and
is continued or skipped when the command is run again (jax_mario.bench_runs).

Honest bookkeeping: the first flag and the win rates count only episodes that began at
the level start; evaluation always plays from the level start (``evaluate`` resets).
"""

from __future__ import annotations

import contextlib
import functools
import time
from pathlib import Path

import numpy as np

from jax_mario import episode_stats, eval_stats, rundir
from jax_mario.bench_runs import (LearnError, SeedRun, config_differences, plan_run, seed_run_dir,
                                  trained_so_far)
from jax_mario.config import Config
from jax_mario.presets import apply_preset

# What bench.py learn changes from the paper's defaults to learn 1-1 within a CPU budget; every
# one is a train.py flag, recorded in the run's config.json, and may be overridden on the command line.
LEARN_SETTINGS = {
    "n_step": 3,                   # 3-step returns carry the x-progress reward back faster
    "train_every": 4,              # one update per 4 agent steps, as Mnih et al. (the paper: 1)
    "epsilon_schedule": "linear",  # explore over the first 40 % of the budget instead of ~400 updates
    "epsilon_end": 0.05,
    "target_every": 500,           # updates, = 2,000 agent steps at train_every 4
    "learning_starts": 2000,
    "stall_steps": 100,            # end episodes stuck in front of a pipe after 100 steps
    "loop": "sequential",          # the order runs A and B in the README were measured with
}
EPISODES = 10**9  # the budget is agent steps, not episodes
MAX_SLOTS = 16  # environments a fresh evaluation plays in lockstep
GREEDY_EPSILON = 0.0


def learn_settings(preset: str | None, total_steps: int, overrides: dict) -> tuple[dict, tuple[str, ...]]:
    """The Config values of every seed's run (but seed and run_dir), and the keys derived from the budget.

    Without a preset: LEARN_SETTINGS and epsilon_steps = 40 % of ``total_steps``, as the
    README's runs A, B and C; with one, its values. Flags in ``overrides`` win either way.
    """
    if preset is None:
        base = {**LEARN_SETTINGS, "epsilon_steps": max(1, int(0.4 * total_steps))}
        derived = () if "epsilon_steps" in overrides else ("epsilon_steps",)
        settings = {**base, **overrides}
    else:
        settings, derived = apply_preset(preset, overrides), ()
    return {**settings, "total_steps": total_steps, "episodes": EPISODES}, derived


def plan_seeds(preset: str | None, total_steps: int, overrides: dict, seeds: list[int],
               run_root: Path) -> tuple[Config, list[SeedRun]]:
    """The command's config (seed 0's, no run_dir) and each seed's run, all checked before any training
    starts. Raises ValueError for bad settings, LearnError for a run directory that does not fit."""
    settings, derived = learn_settings(preset, total_steps, overrides)
    runs = [plan_run(k, seed_run_dir(run_root, preset, k), Config(**{**settings, "seed": k}), derived)
            for k in seeds]
    return Config(**settings), runs


def train_seed(run: SeedRun, preset: str | None, progress=print, progress_bar: bool = True) -> bool:
    """Train (or continue) one seed's run to its budget; False when a signal stopped it first."""
    from jax_mario.actors import ActorError
    from jax_mario.checkpoint import CheckpointError
    from jax_mario.demo import DemoError
    from jax_mario.train import Trainer

    total = run.config.total_steps
    if run.status == "done":
        progress(f"seed {run.seed}: {run.run_dir} is trained ({run.steps} agent steps): training skipped")
        return True
    verb = "continuing" if run.status == "continue" else "training"
    progress(f"seed {run.seed}: {verb} {run.config.variant} from {run.steps} to {total} agent steps in {run.run_dir}")
    try:
        trainer = Trainer(run.config, run.run_dir, resume=run.status == "continue", progress_bar=progress_bar,
                          preset=preset)
    except (CheckpointError, MemoryError, ActorError, DemoError) as e:
        raise LearnError(str(e)) from None
    if trainer.run() != 0:
        raise LearnError(f"training seed {run.seed} failed (see above): {run.run_dir}")
    return trained_so_far(run.run_dir)[0] >= total  # short of it: a signal stopped the run, with a checkpoint


def evaluate_seed(run: SeedRun, episodes: int, epsilon: float, record: str | None = None,
                  progress=print) -> dict:
    """One seed's figures: the first from-start flag and flag counts of training; the evaluation curve
    (evaluations.csv, if the run was evaluated during training); then fresh, from the level start, the
    greedy episode and ``episodes`` at ``epsilon`` of the last params and of the best snapshot (if any),
    and ``episodes`` of the random policy."""
    from jax_mario.checkpoint import CheckpointError, load_params
    from jax_mario.evaluate import Recorder, evaluate
    from jax_mario.evaluation import BEST, Players, read_best
    from jax_mario.components import make_environment

    config = run.config
    with contextlib.ExitStack() as emulators:  # closed at the end: a bench of many seeds does not pile them up
        players = Players(config, min(episodes + 1, MAX_SLOTS))
        emulators.callback(players.close)
        try:
            log = rundir.read_episodes(run.run_dir)
            # The config's head: dueling params evaluate with the dueling network, and a mismatch is an error.
            load = functools.partial(load_params, num_actions=players.num_actions, dueling=config.dueling)
            last = load(run.run_dir / "params.msgpack")
            chosen = read_best(run.run_dir)
            best = load(run.run_dir / BEST) if chosen is not None else None
            evals = rundir.read_evaluations(run.run_dir) if config.eval_every is not None else None
        except CheckpointError as e:
            raise LearnError(str(e)) from None
        figures = {}
        for which, (name, params) in enumerate((("last", last), ("best", best), ("random", None))):
            if name == "best" and best is None:
                continue
            progress(f"seed {run.seed}: {name}{' policy' if params is None else ' params'}, {episodes} fresh "
                     f"episodes{'' if params is None else f' at epsilon {epsilon} and 1 greedy'}")
            figures[name] = players.fresh(params, episodes, epsilon, config.seed, which)
        if record:
            env = emulators.enter_context(contextlib.closing(make_environment(config, render_mode="rgb_array")))
            recorder = emulators.enter_context(contextlib.closing(Recorder(record)))
            evaluate(env, last if best is None else best, 1, GREEDY_EPSILON, config.seed, recorder)
    # The last params' figures are kept in the run directory as evaluate.py --save keeps its own, so
    # bin/compare.py reads them (eval_ metrics).
    (greedy, trained), random = figures["last"], figures["random"][1]
    for eps, result, recorded in ((epsilon, trained, None), (GREEDY_EPSILON, _one(greedy), record if best is None
                                                              else None)):
        result = {"policy": "params", "epsilon": eps, **result}
        rundir.save_evaluation(run.run_dir, rundir.with_settings(result, config, config.seed, str(run.run_dir),
                                                                 recorded))
    from_start, restarted = episode_stats.flag_counts(log)
    steps, seconds = trained_so_far(run.run_dir)
    res = {
        "seed": run.seed, "run_dir": str(run.run_dir), "status": run.status,
        "agent_steps": steps, "train_episodes": len(log["episode"]), "train_seconds": seconds,
        "first_flag": episode_stats.first_flag(log),
        "train_flags_from_start": from_start, "train_flags_restarted": restarted,
        "during": None if evals is None else eval_stats.summary(evals, seconds),
        "eval": {"epsilon": epsilon, "episodes": episodes, **_summary(trained)},
        "greedy": _greedy(greedy),
        "best": None,
        "random": {"episodes": episodes, **_summary(random)},
        "ratio": _ratio(trained["mean_max_x_pos"], random["mean_max_x_pos"]),
    }
    if best is not None:
        best_greedy, best_trained = figures["best"]
        res["best"] = {"agent_steps": chosen["agent_steps"], "minutes": round(chosen["wall_seconds"] / 60, 2),
                       "chosen_by": {k: chosen[k] for k in ("win_rate", "mean_max_x", "greedy_flag")},
                       "eval": {"epsilon": epsilon, "episodes": episodes, **_summary(best_trained)},
                       "greedy": _greedy(best_greedy), "recorded": record}
    return res


def _one(row: dict) -> dict:
    """One episode's row as an evaluation's summary."""
    from jax_mario.evaluate import summarize

    return summarize([row])


def _greedy(row: dict) -> dict:
    return {"flag": bool(row["flag_get"]), "max_x_pos": int(row["max_x_pos"])}


def _summary(result: dict) -> dict:
    return {k: result[k] for k in ("win_rate", "mean_max_x_pos", "max_max_x_pos", "mean_reward")}


def _ratio(a: float, b: float) -> float | None:
    return a / b if b else None


def bench_learn(command: Config, runs: list[SeedRun], preset: str | None = None, fresh_episodes: int = 100,
                record: str | None = None, progress=print, progress_bar: bool = True) -> dict | None:
    """Train every seed of :func:`plan_seeds` to the budget (or continue, or skip), then evaluate each
    afresh at the command's --eval-epsilon; the report, or None when a signal stopped training (the
    same command continues it)."""
    total_steps, epsilon = command.total_steps, command.eval_epsilon
    start = time.perf_counter()
    for run in runs:
        if not train_seed(run, preset, progress, progress_bar):
            progress(f"stopped before seed {run.seed} reached {total_steps} agent steps: run the same "
                     "command again to continue")
            return None
    session = time.perf_counter() - start
    per_seed = []
    for i, run in enumerate(runs):
        res = evaluate_seed(run, fresh_episodes, epsilon, record if i == 0 else None, progress)
        # Only keys derived from the budget can differ: a run continued past its first budget keeps them.
        res["config_changes"] = {k: getattr(run.config, k)
                                 for k in config_differences(run.config, command, ("run_dir", "seed"))}
        per_seed.append(res)
    ratios = [r["ratio"] for r in per_seed if r["ratio"] is not None]
    settings = {k: v for k, v in command.to_dict().items() if k not in ("seed", "run_dir")}
    bests = [r["best"] for r in per_seed if r["best"] is not None]
    return {
        "benchmark": "learn", "preset": preset, "settings": settings, "total_steps": total_steps,
        "fresh_episodes": fresh_episodes, "eval_epsilon": epsilon, "session_train_seconds": session,
        "seeds": per_seed,
        "greedy_flags": sum(r["greedy"]["flag"] for r in per_seed),
        "greedy_clears_during": sum(bool(r["during"] and r["during"]["first_greedy_clear"]) for r in per_seed),
        "mean_win_rate": float(np.mean([r["eval"]["win_rate"] for r in per_seed])),
        "mean_best_win_rate": float(np.mean([b["eval"]["win_rate"] for b in bests])) if bests else None,
        "ratio": float(np.mean(ratios)) if ratios else None,
    }


def _first_flag_text(first: dict | None) -> str:
    if first is None:
        return "none"
    return f"{first['agent_steps']:,} / {first['episode']} / {first['wall_seconds'] / 60:.1f}"


def _when_text(at: dict | None) -> str:
    return "none" if at is None else f"{at['agent_steps']:,} / {at['minutes']:.1f} min"


def _percent(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}"


def print_learn(res: dict) -> None:
    """The report as a table: a row per seed, its evaluation curve and best snapshot, then the summary."""
    s = res["settings"]
    seeds = res["seeds"]
    n, eps = res["fresh_episodes"], res["eval_epsilon"]
    where = "the corridor" if s["env"] == "corridor" else f"{s['world']}-{s['stage']}"
    print(f"learn benchmark: {res['preset'] or 'LEARN_SETTINGS'}, {s['variant']} on {where}, "
          f"{res['total_steps']:,} agent steps a seed, {len(seeds)} seed(s); fresh, from the level start: "
          f"{n} episodes at epsilon {eps} and 1 greedy of the last params (and of the best snapshot), {n} random")
    print(f"  {'seed':>4} {'steps':>9} {'train min':>9}  {'first flag: steps / ep / min':<29} "
          f"{'flags start/rest.':>17} {'win %':>6} {'mean x':>7} {'best x':>7} {'greedy x':>11} "
          f"{'random x':>9} {'ratio':>6}")
    for r in seeds:
        e, g = r["eval"], r["greedy"]
        greedy = f"{g['max_x_pos']}{' flag' if g['flag'] else ''}"
        ratio = f"{r['ratio']:.2f}" if r["ratio"] is not None else "-"
        print(f"  {r['seed']:>4} {r['agent_steps']:>9,} {r['train_seconds'] / 60:>9.1f}  "
              f"{_first_flag_text(r['first_flag']):<29} "
              f"{r['train_flags_from_start']:>8} / {r['train_flags_restarted']:<6} {100 * e['win_rate']:>6.0f} "
              f"{e['mean_max_x_pos']:>7.0f} {e['max_max_x_pos']:>7} {greedy:>11} "
              f"{r['random']['mean_max_x_pos']:>9.0f} {ratio:>6}")
        d, b = r["during"], r["best"]
        if d is not None:
            share = "-" if d["eval_share"] is None else f"{100 * d['eval_share']:.1f} %"
            print(f"       during training ({d['evaluations']} evaluations, {share} of the wall time): first greedy "
                  f"clear {_when_text(d['first_greedy_clear'])}; first win rate >= 50 % "
                  f"{_when_text(d['first_win_rate_50'])}; last 5: win {_percent(d['last5_win_rate'])} %, mean x "
                  f"{d['last5_mean_max_x']:.0f}")
        if b is not None:
            bg = f"{b['greedy']['max_x_pos']}{' flag' if b['greedy']['flag'] else ''}"
            print(f"       best snapshot (step {b['agent_steps']:,}, chosen at win {_percent(b['chosen_by']['win_rate'])} "
                  f"%): fresh win {_percent(b['eval']['win_rate'])} %, mean x {b['eval']['mean_max_x_pos']:.0f}, "
                  f"greedy {bg}")
        if r["config_changes"]:
            print(f"       note: seed {r['seed']}'s run keeps its own {r['config_changes']} from its first budget")
    ratio = f"{res['ratio']:.2f}" if res["ratio"] is not None else "-"
    print(f"  greedy episode of the last params reached the flag in {res['greedy_flags']} of {len(seeds)} seed(s), "
          f"during training in {res['greedy_clears_during']}; mean fresh win rate {100 * res['mean_win_rate']:.1f} % "
          f"(last params), {_percent(res['mean_best_win_rate'])} % (best snapshots) at epsilon {eps}; mean ratio "
          f"trained / random mean max x_pos {ratio}   (runs: {', '.join(r['run_dir'] for r in seeds)})")
