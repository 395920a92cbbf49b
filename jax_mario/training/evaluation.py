"""Evaluation during training, and the best snapshot (``--eval-every``).

Dopamine and CleanRL judge an agent by episodes played apart from training; the most used
Mario project keeps a model whenever its test episode reaches the flag. Here, at every
``eval_every``-th agent step the online params play, from the level start, one greedy episode
(epsilon 0: the deterministic emulator plays it the same way each time) and ``eval_episodes``
at ``eval_epsilon`` (the paper's 0.02, section 5), on environments of their own: nothing of it
enters the replay buffer or the training's counters, and its draws come from the run's seed and
the step alone, so a resumed run writes the same rows as one that never stopped. With
``eval_sticky`` the epsilon episodes play under sticky actions (Machado et al. 2018: each frame
repeats the previous frame's buttons with that probability), so that the rows, the best
snapshot among them, follow how the agent plays off its path (Go-Explore tests every policy so);
the greedy episode stays on the deterministic emulator, where a greedy clear is what it is.

Each evaluation is a row of ``evaluations.csv`` (rundir.EVAL_COLUMNS) and TensorBoard scalars
under ``eval/``. An evaluation that beats every earlier one (win rate, then mean max x_pos)
writes its params to ``best.msgpack`` and its row to ``best.json``; one whose greedy episode
reaches the flag writes them to ``clear.msgpack`` and ``clear.json`` (the latest such, as that
Mario project keeps its model: the params to watch clear the level), and with ``keep_clears`` to
``snapshots/clear-STEP.msgpack`` as well, every one of them: the members of a snapshot ensemble
(jax_mario.learner.ensemble); ``keep_evals`` keeps every evaluation's as ``snapshots/eval-STEP.msgpack``.
Choosing the best of many evaluations flatters it: the figure to report for a chosen snapshot is a fresh evaluation on
other seeds (:data:`FRESH_STREAM`, bin/bench.py learn), never the episodes that chose it.
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax

from jax_mario.config import Config
from jax_mario.learner.ensemble import q_values
from jax_mario.playback.episodes import episode_rngs, play, summarize
from jax_mario.storage import rundir
from jax_mario.storage.checkpoint import save_params
from jax_mario.storage.files import atomic_write
from jax_mario.storage.rundir import BEST, BEST_ROW, CLEAR, CLEAR_ROW
from jax_mario.training.build import make_environment

# The streams of the evaluation draws: during training (with the step), and the fresh ones of a
# chosen snapshot, which must not reuse the episodes that chose it.
DURING_STREAM, FRESH_STREAM = 1, 2
STICKY_STREAM = 5  # beside (seed, DURING_STREAM, step): the sticky episodes' draws, apart from the greedy one's
MAX_SLOTS = 16  # environments played in lockstep: one forward pass serves them all
SNAPSHOTS = "snapshots"  # --keep-clears: every greedy clear's params, beside best.msgpack and clear.msgpack


def snapshot_name(agent_steps: int) -> str:
    """The name --keep-clears gives a greedy clear's params (and row) in SNAPSHOTS: zero-padded, so that
    a glob lists them in the order of training."""
    return f"clear-{agent_steps:010d}"


def eval_name(agent_steps: int) -> str:
    """``eval-0000500000``: the params of the evaluation at that step (``--keep-evals``), a member of a snapshot
    ensemble (Huang et al. 2017) whether or not its greedy episode cleared."""
    return f"eval-{agent_steps:010d}"


def average_name(agent_steps: int) -> str:
    """``average-0000500000``: the moving average at an evaluation's step (``--average-updates``)."""
    return f"average-{agent_steps:010d}"


def due(before: int, after: int, every: int | None) -> bool:
    """Whether agent steps ``before`` -> ``after`` (one loop step, num_envs steps) reach a multiple of
    ``every``: with several environments the evaluation falls on the first step at or past it."""
    return every is not None and after // every > before // every


def score(row: dict) -> tuple[float, float]:
    """What makes one evaluation better than another: its win rate, then its mean max x_pos."""
    return float(row["win_rate"]), float(row["mean_max_x"])


def eval_row(agent_steps: int, episodes: int, wall: float, greedy: dict, explored: dict, seconds: float) -> dict:
    """The evaluations.csv row of one evaluation: the greedy episode's row and the ``summarize``d
    epsilon episodes, at training's agent step, episode count and wall seconds."""
    return {"agent_steps": agent_steps, "episodes": episodes, "wall_seconds": round(wall, 3),
            "greedy_flag": int(greedy["flag_get"]), "greedy_max_x": greedy["max_x_pos"],
            "win_rate": explored["win_rate"], "mean_max_x": explored["mean_max_x_pos"],
            "best_max_x": explored["max_max_x_pos"], "eval_seconds": round(seconds, 3)}


class Players:
    """Environments of their own and a thread pool, playing a params' episodes in lockstep
    (jax_mario.playback.episodes.play); ``apply_fn`` defaults to the network the params are (one Q-network's or
    a snapshot ensemble's, jax_mario.learner.ensemble.q_values); ``sticky`` plays
    them under sticky actions (Machado et al. 2018)."""

    def __init__(self, config: Config, slots: int, apply_fn=None, sticky: float = 0.0):
        self.envs = [make_environment(config, sticky=sticky) for _ in range(slots)]
        self.pool = ThreadPoolExecutor(max_workers=min(slots, os.cpu_count() or 1))
        self.num_actions = int(self.envs[0].action_space.n)
        self.q_fn = jax.jit(apply_fn or q_values)

    def play(self, params, epsilons: list[float], key: tuple[int, ...], progress=None) -> list[dict]:
        return play(self.envs, self.q_fn, params, epsilons, episode_rngs(key, len(epsilons)), self.pool,
                    progress=progress)

    def fresh(self, params, episodes: int, epsilon: float, seed: int, which: int) -> tuple[dict, dict]:
        """A fresh evaluation of chosen params (``which`` tells snapshots apart): the greedy episode
        and ``episodes`` at ``epsilon`` on draws of their own (FRESH_STREAM), never those of the
        evaluations that chose them; ``(greedy episode's row, summary of the others)``. Without
        params, ``episodes`` of the uniformly random policy (and its first as the 'greedy' row)."""
        epsilons = [1.0] * episodes if params is None else [0.0] + [epsilon] * episodes
        played = self.play(params, epsilons, (seed, FRESH_STREAM, which))
        return played[0], summarize(played if params is None else played[1:])

    def close(self) -> None:
        self.pool.shutdown()
        for env in self.envs:
            env.close()


class NoEvaluation:
    """Without --eval-every: never due, nothing kept."""

    last = None  # the latest row (the progress bar shows it)
    first_clear = None  # agent steps of the first greedy clear

    def due(self, before: int, after: int) -> bool:
        return False

    def state(self) -> dict:
        return {}

    def close(self) -> None:
        pass


class Evaluation(NoEvaluation):
    """The evaluations of one run: when they fall, their rows, the best so far (see the module doc)."""

    def __init__(self, config: Config, run_dir: Path, apply_fn, state: dict | None = None):
        self.config, self.run_dir = config, Path(run_dir)
        state = state or {}
        self.rows = int(state.get("rows", 0))
        self.best = state.get("best")  # the best row so far, or None
        self.last = state.get("last")  # the latest row, or None (the progress bar shows it)
        self.seconds = float(state.get("seconds", 0.0))  # all evaluations' wall seconds
        self.first_clear = state.get("first_clear")  # agent steps of the first greedy clear, or None
        slots = min(config.eval_episodes + (not config.eval_sticky), MAX_SLOTS)
        self.players = Players(config, slots, apply_fn, sticky=config.eval_sticky)
        self.greedy = Players(config, 1, apply_fn) if config.eval_sticky else None  # its own, deterministic
        keep = self.rows if state else None  # a resumed run cuts the file back to its checkpoint's rows
        self.log = rundir.CsvLog(self.run_dir / "evaluations.csv", rundir.EVAL_COLUMNS, keep)

    def due(self, before: int, after: int) -> bool:
        return due(before, after, self.config.eval_every)

    def evaluate(self, params, agent_steps: int, episodes: int, wall: float, tb=None) -> dict:
        """Play the greedy episode and the epsilon ones; log the row; keep the params if best; the row."""
        c = self.config
        start = time.perf_counter()
        key = (c.seed, DURING_STREAM, agent_steps)
        if self.greedy is None:
            played = self.players.play(params, [0.0] + [c.eval_epsilon] * c.eval_episodes, key)
            greedy, explored = played[0], played[1:]
        else:
            greedy = self.greedy.play(params, [0.0], key)[0]
            explored = self.players.play(params, [c.eval_epsilon] * c.eval_episodes, (*key, STICKY_STREAM))
        row = eval_row(agent_steps, episodes, wall, greedy, summarize(explored), time.perf_counter() - start)
        self.log.write(row)
        self.rows += 1
        self.seconds += row["eval_seconds"]
        self.last = row
        if tb is not None:
            for name in rundir.EVAL_COLUMNS[3:]:
                tb.add_scalar(f"eval/{name}", row[name], agent_steps)
        if self.best is None or score(row) > score(self.best):
            self._keep(params, row, BEST, BEST_ROW)
            self.best = row
        if row["greedy_flag"]:
            if self.first_clear is None:
                self.first_clear = agent_steps
            self._keep(params, row, CLEAR, CLEAR_ROW)
            if c.keep_clears:
                name = snapshot_name(agent_steps)
                self._keep(params, row, f"{SNAPSHOTS}/{name}.msgpack", f"{SNAPSHOTS}/{name}.json")
        if c.keep_evals:
            name = eval_name(agent_steps)
            self._keep(params, row, f"{SNAPSHOTS}/{name}.msgpack", f"{SNAPSHOTS}/{name}.json")
        return row

    def keep_average(self, average, agent_steps: int) -> None:
        """With ``--average-updates``, the moving average of the params just evaluated, as
        ``snapshots/average-STEP.msgpack``: the same evaluation's online params and their average,
        paired for fresh episodes (the row measured the online ones, so no row file)."""
        if average is not None:
            (self.run_dir / SNAPSHOTS).mkdir(exist_ok=True)
            save_params(self.run_dir / SNAPSHOTS / f"{average_name(agent_steps)}.msgpack", average)

    def _keep(self, params, row: dict, params_file: str, row_file: str) -> None:
        # The params first: a row file never names params that are not on disk.
        (self.run_dir / params_file).parent.mkdir(exist_ok=True)
        save_params(self.run_dir / params_file, params)
        atomic_write(self.run_dir / row_file, json.dumps(row, indent=1).encode())

    def state(self) -> dict:
        return {"rows": self.rows, "best": self.best, "last": self.last, "seconds": self.seconds,
                "first_clear": self.first_clear}

    def close(self) -> None:
        self.log.close()
        self.players.close()
        if self.greedy is not None:
            self.greedy.close()


def make_evaluation(config: Config, run_dir: Path, apply_fn, state: dict | None = None):
    """The run's evaluations (``state`` from its checkpoint on resume), or none without --eval-every."""
    if config.eval_every is None:
        return NoEvaluation()
    return Evaluation(config, run_dir, apply_fn, state)
