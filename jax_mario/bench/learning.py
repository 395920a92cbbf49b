"""The learning benchmark: train on 1-1 for one or more seeds, then each trained policy against random.

``python bin/bench.py learn`` (see jax_mario.cli.bench for the CLI). Without ``--preset`` the
settings it changes from the paper's are :data:`LEARN_SETTINGS` (each a train.py flag);
with one, the preset's (jax_mario.presets). Every seed's run has its own directory and
is continued or skipped when the command is run again (jax_mario.bench.runs).

Honest bookkeeping: the first flag and the win rates count only episodes that began at
the level start; evaluation always plays from the level start (``evaluate`` resets).
"""

from __future__ import annotations

import contextlib
import functools
import time
from pathlib import Path

import numpy as np

from jax_mario.analysis import episode_stats, eval_stats
from jax_mario.bench.runs import LearnError, SeedRun, plan_run, seed_run_dir
from jax_mario.config import Config, config_differences
from jax_mario.presets import apply_preset
from jax_mario.storage import rundir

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
    "loop": "sequential",          # the order runs A and B in docs/results.md were measured with
}
EPISODES = 10**9  # the budget is agent steps, not episodes
MAX_SLOTS = 16  # environments a fresh evaluation plays in lockstep
GREEDY_EPSILON = 0.0
STICKY_WHICH = 3  # the fresh draws of the sticky evaluation: apart from last (0), best (1), random (2)


def learn_settings(preset: str | None, total_steps: int, overrides: dict) -> tuple[dict, tuple[str, ...]]:
    """The Config values of every seed's run (but seed and run_dir), and the keys derived from the budget.

    Without a preset: LEARN_SETTINGS and epsilon_steps = 40 % of ``total_steps``, as
    the runs A, B and C of docs/results.md; with one, its values. Flags in ``overrides`` win either way.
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
    from jax_mario.demo.cache import DemoError
    from jax_mario.envs.actors import ActorError
    from jax_mario.storage.files import FileError
    from jax_mario.training.trainer import Trainer

    total = run.config.total_steps
    if run.status == "done":
        progress(f"seed {run.seed}: {run.run_dir} is trained ({run.steps} agent steps): training skipped")
        return True
    verb = "continuing" if run.status == "continue" else "training"
    progress(f"seed {run.seed}: {verb} {run.config.variant} from {run.steps} to {total} agent steps in {run.run_dir}")
    try:
        trainer = Trainer(run.config, run.run_dir, resume=run.status == "continue", progress_bar=progress_bar,
                          preset=preset)
    except (FileError, MemoryError, ActorError, DemoError) as e:
        raise LearnError(str(e)) from None
    outcome = trainer.run()
    if outcome.exit_code != 0:
        why = outcome.reason + (f": {outcome.detail}" if outcome.detail else "")
        raise LearnError(f"training seed {run.seed} failed ({why}): {run.run_dir}")
    try:  # short of the budget: a signal stopped the run, with a checkpoint
        return rundir.trained_so_far(run.run_dir)[0] >= total
    except FileError as e:
        raise LearnError(str(e)) from None


def evaluate_seed(run: SeedRun, episodes: int, epsilon: float, record: str | None = None,
                  progress=print, sticky: float = 0.0) -> dict:
    """One seed's figures: the first from-start flag and flag counts of training; the evaluation curve
    (evaluations.csv, if the run was evaluated during training); then fresh, from the level start, the
    greedy episode and ``episodes`` at ``epsilon`` of the last params and of the best snapshot (if any),
    and ``episodes`` of the random policy; with ``sticky`` > 0, the best snapshot's (else the last
    params') again under sticky actions (Machado et al. 2018): one that memorised a path fails there."""
    from jax_mario.playback.episodes import Recorder, evaluate
    from jax_mario.storage.checkpoint import load_params
    from jax_mario.storage.files import FileError
    from jax_mario.storage.rundir import read_best
    from jax_mario.training.build import make_environment
    from jax_mario.training.evaluation import BEST, Players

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
            steps, seconds = rundir.trained_so_far(run.run_dir)
        except FileError as e:
            raise LearnError(str(e)) from None
        figures = {}
        for which, (name, params) in enumerate((("last", last), ("best", best), ("random", None))):
            if name == "best" and best is None:
                continue
            progress(f"seed {run.seed}: {name}{' policy' if params is None else ' params'}, {episodes} fresh "
                     f"episodes{'' if params is None else f' at epsilon {epsilon} and 1 greedy'}")
            figures[name] = players.fresh(params, episodes, epsilon, config.seed, which)
        shaky_name = "last" if best is None else "best"  # the params the sticky evaluation plays
        if sticky:
            params = last if best is None else best
            progress(f"seed {run.seed}: {shaky_name} params under sticky actions p={sticky}, {episodes} fresh "
                     f"episodes at epsilon {epsilon} and 1 greedy")
            shaky = emulators.enter_context(contextlib.closing(Players(config, min(episodes + 1, MAX_SLOTS),
                                                                       sticky=sticky)))
            figures["sticky"] = shaky.fresh(params, episodes, epsilon, config.seed, STICKY_WHICH)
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
    if sticky:
        shaky_greedy, shaky = figures["sticky"]
        res["sticky"] = {"p": sticky, "params": shaky_name,
                         "eval": {"epsilon": epsilon, "episodes": episodes, **_summary(shaky)},
                         "greedy": _greedy(shaky_greedy)}
    res["demo"] = demo_figures(config, run.run_dir, res["during"])
    return res


def demo_figures(config: Config, run_dir: Path, during: dict | None) -> dict | None:
    """A run with ``--demo search``: its demonstration's length and search time (with its repairs',
    ``--demo-repairs``), and the first greedy clear's wall minutes with the searches' added (the
    issue's clock starts before the search)."""
    if config.demo != "search" or config.env == "corridor":
        return None
    from jax_mario.demo.cache import cache_path, read_demo
    from jax_mario.training.build import demo_cache

    demo = read_demo(cache_path(demo_cache(run_dir), config.world, config.stage, config.actions, config.frame_skip,
                                config.reward))
    if demo is None:
        return None
    search = demo.search_seconds / 60
    figures = {"agent_steps": len(demo), "search_minutes": round(search, 2)}
    if config.demo_repairs:
        from jax_mario.demo.repairs import read_cached, repairs_path

        repairs = read_cached(repairs_path(demo_cache(run_dir), demo, config.demo_repairs), demo) or []
        minutes = sum(r.search_seconds for r in repairs) / 60
        figures.update(repairs=len(repairs), repairs_at_flag=sum(r.flag for r in repairs),
                       repair_minutes=round(minutes, 2))
        search += minutes
    clear = during and during["first_greedy_clear"]
    return {**figures,
            "first_greedy_clear_minutes_with_search": round(clear["minutes"] + search, 2) if clear else None}


def _one(row: dict) -> dict:
    """One episode's row as an evaluation's summary."""
    from jax_mario.playback.episodes import summarize

    return summarize([row])


def _greedy(row: dict) -> dict:
    return {"flag": bool(row["flag_get"]), "max_x_pos": int(row["max_x_pos"])}


def _summary(result: dict) -> dict:
    return {k: result[k] for k in ("win_rate", "mean_max_x_pos", "max_max_x_pos", "mean_reward")}


def _ratio(a: float, b: float) -> float | None:
    return a / b if b else None


def bench_learn(command: Config, runs: list[SeedRun], preset: str | None = None, fresh_episodes: int = 100,
                record: str | None = None, progress=print, progress_bar: bool = True,
                sticky: float = 0.0) -> dict | None:
    """Train every seed of :func:`plan_seeds` to the budget (or continue, or skip), then evaluate each
    afresh at the command's --eval-epsilon (and under ``sticky`` actions); the report, or None when a
    signal stopped training (the same command continues it)."""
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
        res = evaluate_seed(run, fresh_episodes, epsilon, record if i == 0 else None, progress, sticky)
        # Only keys derived from the budget can differ: a run continued past its first budget keeps them.
        res["config_changes"] = {k: getattr(run.config, k)
                                 for k in config_differences(run.config, command, ("run_dir", "seed"))}
        per_seed.append(res)
    ratios = [r["ratio"] for r in per_seed if r["ratio"] is not None]
    settings = {k: v for k, v in command.to_dict().items() if k not in ("seed", "run_dir")}
    bests = [r["best"] for r in per_seed if r["best"] is not None]
    return {
        "benchmark": "learn", "preset": preset, "settings": settings, "total_steps": total_steps,
        "fresh_episodes": fresh_episodes, "eval_epsilon": epsilon, "sticky": sticky,
        "session_train_seconds": session,
        "seeds": per_seed,
        "greedy_flags": sum(r["greedy"]["flag"] for r in per_seed),
        "greedy_clears_during": sum(bool(r["during"] and r["during"]["first_greedy_clear"]) for r in per_seed),
        "mean_win_rate": float(np.mean([r["eval"]["win_rate"] for r in per_seed])),
        "mean_best_win_rate": float(np.mean([b["eval"]["win_rate"] for b in bests])) if bests else None,
        "mean_sticky_win_rate": float(np.mean([r["sticky"]["eval"]["win_rate"] for r in per_seed])) if sticky else None,
        "ratio": float(np.mean(ratios)) if ratios else None,
    }
