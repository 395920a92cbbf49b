"""One wrong action on the greedy path: is it fatal, and how soon? A robustness probe.

An episode at epsilon 0.02 takes about one random action in fifty agent steps, so a greedy
policy's win rate there is roughly the product, over its path, of surviving one wrong action
at each step. The deterministic emulator rewards memorising one path (Machado et al. 2018,
section 5), and Go-Explore's robustified policies are judged by how they survive such noise
(Ecoffet et al. 2021). This probe measures the factor directly: it plays the greedy episode
once, keeping a save state before every step; then, for every ``every``-th step t and every
action a other than the greedy one, it restores the state at t, plays a, and lets the greedy
policy go on, to the episode's end or for ``horizon`` more steps. Each branch ends in a flag,
a death (or a stall), or alive at the horizon.

Without a horizon the branches give, step by step, the chance that one random action there
loses the episode, and from it a prediction of the epsilon win rate:
prod_t (1 - epsilon * (1/n) * sum_{a != g_t} lost(t, a)) (a random action is uniform over all
n, the greedy one among them), each sampled step standing for ``every`` steps; it ignores a
second random action after a first, which may compound the first or undo it, so it bounds the
win rate neither way (measured: 19.1 % predicted and 19 % fresh; 35 % and 49 %, docs/results.md).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from jax_mario.playback.episodes import Start, play

COLUMNS = ("step", "x_pos", "greedy", "action", "outcome", "end_x", "steps_after")
QUICK = 10  # a branch lost within this many steps of its wrong action had no time to recover


def greedy_path(env, q_fn, params) -> tuple[list[Start], list[int], dict]:
    """Play the greedy episode from the level start: before each step, a :class:`Start` at that
    step's save state (no action drawn yet), the greedy action, and the episode's row at the end."""
    obs, info = env.reset()
    starts, actions, reward, max_x, length = [], [], 0.0, int(info["x_pos"]), 0
    while True:
        starts.append(Start(0, env.snapshot(), reward, max_x, length))
        action = int(np.asarray(q_fn(params, obs[None])).argmax(axis=-1)[0])
        actions.append(action)
        obs, r, terminated, truncated, info = env.step(action)
        reward, max_x, length = reward + float(r), max(max_x, int(info["x_pos"])), length + 1
        if terminated or truncated:
            return starts, actions, {"reward": reward, "max_x_pos": max_x, "flag_get": bool(info["flag_get"]),
                                     "length": length}


def outcome(row: dict) -> str:
    """A branch's end: ``flag``, ``alive`` (cut at the horizon) or ``lost`` (died or stalled)."""
    return "flag" if row["flag_get"] else "alive" if row.get("cut") else "lost"


def probe(players, params, every: int = 1, horizon: int | None = None, progress=None,
          chunk: int = 64) -> tuple[dict, list[dict]]:
    """Branch off the greedy path with every other action at every ``every``-th step (module
    docstring). ``players``: a jax_mario.training.evaluation.Players (environments, pool, jitted Q-network);
    the branches play in lockstep, ``chunk`` at a time, ``progress`` told after each chunk.
    Returns the greedy episode's row and one row per branch (COLUMNS)."""
    starts, actions, greedy = greedy_path(players.envs[0], players.q_fn, params)
    n = players.num_actions
    branches = [(t, a) for t in range(0, len(starts), every) for a in range(n) if a != actions[t]]
    rows = []
    for first in range(0, len(branches), chunk):
        begins = [Start(j, starts[t].snapshot, starts[t].reward, starts[t].max_x, t, a,
                        None if horizon is None else t + 1 + horizon)
                  for j, (t, a) in enumerate(branches[first:first + chunk])]
        rows += play(players.envs, players.q_fn, params, [0.0] * len(begins),
                     [np.random.default_rng(0)] * len(begins), players.pool, starts=begins)
        if progress is not None:
            progress(f"{len(rows)}/{len(branches)} branches, {sum(outcome(r) == 'lost' for r in rows)} lost")
    xs = [s.snapshot.x for s in starts]
    return greedy, [{"step": t, "x_pos": xs[t], "greedy": actions[t], "action": a, "outcome": outcome(r),
                     "end_x": r["max_x_pos"], "steps_after": r["length"] - t - 1}
                    for (t, a), r in zip(branches, rows)]


def summarize(greedy: dict, rows: list[dict], num_actions: int, every: int, epsilon: float = 0.02,
              horizon: int | None = None) -> dict:
    """The probe's figures: the share of wrong actions lost, lost within QUICK steps, per action;
    and, without a horizon, the epsilon win rate predicted from them (module docstring)."""
    lost = np.array([r["outcome"] == "lost" for r in rows])
    quick = np.array([r["outcome"] == "lost" and r["steps_after"] < QUICK for r in rows])
    by_action = {a: float(lost[[r["action"] == a for r in rows]].mean())
                 for a in range(num_actions) if any(r["action"] == a for r in rows)}
    result = {"greedy": greedy, "branches": len(rows), "every": every, "horizon": horizon,
              "lost": float(lost.mean()), "lost_within_quick": float(quick.mean()), "quick": QUICK,
              "lost_by_action": by_action}
    if horizon is None:
        steps = sorted({r["step"] for r in rows})
        per_step = [lost[[r["step"] == t for r in rows]].sum() / num_actions for t in steps]
        result["predicted_win_rate"] = float(np.prod([(1 - epsilon * p) ** every for p in per_step])) \
            if greedy["flag_get"] else 0.0
        result["epsilon"] = epsilon
    return result


def write_rows(path: Path, rows: list[dict]) -> None:
    """The branches as CSV, one row each (COLUMNS)."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
