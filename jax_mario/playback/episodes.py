"""Play saved params (or the random policy) and record the episodes (paper section 4).

The paper showed three recordings: a random agent, its DQN and its DDQN. Here
:func:`evaluate` plays any of them for N episodes and reports the win rate, the
mean and max of each episode's furthest x_pos and the mean reward;
:class:`Recorder` writes every emulator frame at full resolution as GIF or MP4, and
:func:`write_trace` every step's Q-values, as CSV.

The emulator is deterministic, so at epsilon 0 every episode of a greedy policy is
the same episode; the paper's agents always kept epsilon 0.02.
"""

from __future__ import annotations

import csv
import warnings
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np

from jax_mario.learner.ensemble import q_values
from jax_mario.learner.policy import make_policy

RECORD_FORMATS = (".gif", ".mp4")
NES_FPS = 60
GIF_EVERY = 3  # GIF delays come in 10 ms units and browsers floor them at 20 ms: play 20 of 60 frames/s
TRACE_COLUMNS = ("episode", "step", "x_pos", "action", "explored")  # then q_<action> for each action


class Recorder:
    """Streams full-resolution frames to a GIF (every third frame, real time) or an MP4 (60 fps)."""

    def __init__(self, path: Path):
        import imageio.v2 as imageio

        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in RECORD_FORMATS:
            raise ValueError(f"cannot record to {self.path}: valid formats are {', '.join(RECORD_FORMATS)}")
        if suffix == ".gif":
            self._writer = imageio.get_writer(self.path, mode="I", duration=1000 * GIF_EVERY / NES_FPS, loop=0)
            self._every = GIF_EVERY
        else:
            self._writer = imageio.get_writer(self.path, fps=NES_FPS, codec="libx264", quality=7,
                                              macro_block_size=16)
            self._every = 1
        self._count = 0

    def add(self, frames) -> None:
        for frame in frames:
            if self._count == 0:
                with warnings.catch_warnings():
                    # The first MP4 frame starts ffmpeg by fork and exec: safe, though Python warns
                    # about forking a multithreaded (JAX) process.
                    warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
                    self._writer.append_data(frame)
            elif self._count % self._every == 0:
                self._writer.append_data(frame)
            self._count += 1

    def close(self) -> None:
        self._writer.close()


def evaluate(env, params=None, episodes: int = 10, epsilon: float = 0.0, seed: int = 0,
             recorder: Recorder | None = None, progress=None, trace: list | None = None) -> dict:
    """Play ``episodes`` episodes: epsilon-greedy on ``params``, or uniformly random if None.

    Returns the summary and, per episode, reward, max x_pos, flag and length. With a
    ``trace`` list (and params), every step appends its x_pos, action, Q-values and
    whether the action was off the greedy one. The network follows the params: the
    paper's head or the dueling one (Wang et al. 2016), read from their layer names, or the
    mean of a stack's members (jax_mario.learner.ensemble).
    """
    n = int(env.action_space.n)
    act = make_policy(q_values) if params is not None else None
    q_fn = jax.jit(q_values) if trace is not None and params is not None else None
    key, rng = jax.random.key(seed), np.random.default_rng(seed)
    rows = []
    t = 0
    for episode in range(episodes):
        obs, info = env.reset(seed=seed + episode)
        if recorder is not None:
            recorder.add(env.frames)
        reward, max_x, length, done = 0.0, int(info["x_pos"]), 0, False
        while not done:
            if act is None:
                action = int(rng.integers(n))
            else:
                action = int(act(params, obs[None], epsilon, jax.random.fold_in(key, t))[0])
            if q_fn is not None:
                q = np.asarray(q_fn(params, obs[None])[0])
                trace.append({"episode": episode + 1, "step": length, "x_pos": int(info["x_pos"]),
                              "action": action, "explored": int(action != int(q.argmax())), "q": q.tolist()})
            obs, r, terminated, truncated, info = env.step(action)
            if recorder is not None:
                recorder.add(env.frames)
            reward, max_x, length, t = reward + r, max(max_x, int(info["x_pos"])), length + 1, t + 1
            done = terminated or truncated
        rows.append({"reward": reward, "max_x_pos": max_x, "flag_get": bool(info["flag_get"]), "length": length})
        if progress is not None:
            progress(f"episode {episode + 1}/{episodes}: reward {reward:.0f}, max x_pos {max_x}, "
                     f"{'flag' if info['flag_get'] else 'no flag'}, {length} steps")
    return {"policy": "random" if params is None else "params", "epsilon": None if params is None else epsilon,
            **summarize(rows)}


def write_trace(path: Path, rows: list[dict], action_names: list[str]) -> None:
    """An :func:`evaluate` trace as a per-step CSV (``bin/evaluate.py --trace``; bin/plot.py --trace draws
    it): episode, step, x_pos, action, explored, then one Q-value column per action."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*TRACE_COLUMNS, *(f"q_{name}" for name in action_names)])
        for r in rows:
            w.writerow([r[c] for c in TRACE_COLUMNS] + [f"{q:.4f}" for q in r["q"]])


def wilson_interval(wins: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a win rate (Wilson 1927): its bounds stay in [0, 1] and it does not
    collapse to a point at 0 or n wins, as the normal approximation does (scipy's binomtest)."""
    # Imported here, not at the top: scipy.stats costs ~1-2 s in every process that loads this module.
    from scipy import stats

    ci = stats.binomtest(int(wins), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def summarize(rows: list[dict]) -> dict:
    """The figures of played episodes (rows of reward, max_x_pos, flag_get, length): the win rate and its
    95 % Wilson interval, the mean and max of the max x_pos, the mean reward, and the rows themselves."""
    xs = [r["max_x_pos"] for r in rows]
    wins = sum(bool(r["flag_get"]) for r in rows)
    return {
        "episodes": len(rows),
        "win_rate": float(np.mean([r["flag_get"] for r in rows])),
        "win_rate_ci": list(wilson_interval(wins, len(rows))),
        "mean_max_x_pos": float(np.mean(xs)),
        "max_max_x_pos": int(np.max(xs)),
        "mean_reward": float(np.mean([r["reward"] for r in rows])),
        "per_episode": rows,
    }


def episode_rngs(key: tuple[int, ...], episodes: int) -> list[np.random.Generator]:
    """One generator per episode, from ``key`` and the episode's index alone: an episode's draws do
    not depend on which environment plays it, or when."""
    return [np.random.default_rng([*key, j]) for j in range(episodes)]


@dataclass
class Start:
    """How an episode begins: from the level start, or, having followed the greedy leader to its
    step ``length``, from the leader's save state there with its own first action already drawn.
    With ``until``, the episode is cut when its length reaches it (a probe's horizon)."""

    j: int
    snapshot: object = None
    reward: float = 0.0
    max_x: int = 0
    length: int = 0
    action: int | None = None
    until: int | None = None


def _bucket(k: int, slots: int) -> int:
    """The batch a forward pass over ``k`` environments is padded to: a power of two (one trace each)."""
    return min(slots, 1 << (k - 1).bit_length())


def play(envs, q_fn, params, epsilons, rngs, pool=None, starts: list[Start] | None = None,
         progress=None) -> list[dict]:
    """Play one episode per entry of ``epsilons`` from the level start, on ``envs`` in lockstep.

    Episode j explores with probability ``epsilons[j]`` at each step, its draws from ``rngs[j]``
    (a uniform draw, then the random action if it explores); epsilon 1 is the uniformly random
    policy and needs no params. Each step, one jitted forward pass ``q_fn(params, obs)`` over the
    environments playing gives the greedy actions; ``pool`` steps them in parallel (nes-py
    releases the GIL).

    The emulator is deterministic, so an epsilon episode is the greedy episode until its first
    random action that differs from the greedy one: with an epsilon-0 episode among them (the
    first, the leader) the others follow it without emulating, drawing along its steps, and
    begin from its save state where they part (``env.snapshot()``; a copy of its row if they never
    do). At epsilon 0.02 that spares about 60 agent steps an episode. Under sticky actions
    every episode plays from the level start, the environment's draws seeded by the episode's
    own. Given ``starts``, episode j begins as ``starts[j]`` says instead, and none leads (the
    perturbation probe's branches); a row cut at its ``until`` says ``cut``. ``progress(done, wins)``, if
    given, hears the count of episodes ended and of flags among them as episodes end. Returns per episode, in
    order: reward, max_x_pos, flag_get and length, as :func:`evaluate`.
    """
    n, slots = int(envs[0].action_space.n), len(envs)
    rows: list[dict | None] = [None] * len(epsilons)
    obs = np.zeros((slots, *envs[0].observation_space.shape), envs[0].observation_space.dtype)
    playing: list[dict | None] = [None] * slots  # each environment's episode, if any
    # Sticky actions (MarioEnv.sticky) make the emulator stochastic: nobody follows a leader there.
    deterministic = not getattr(envs[0], "sticky", 0)
    leader = next((j for j, e in enumerate(epsilons) if e == 0), None) \
        if params is not None and deterministic and starts is None else None
    pending = deque(starts if starts is not None else
                    (Start(j) for j in range(len(epsilons)) if leader is None or j == leader))
    followers = [j for j in range(len(epsilons)) if leader is not None and j != leader]
    done = wins = 0  # episodes ended, and flags among them, for ``progress``

    def begin(i: int, start: Start) -> None:
        # With sticky actions the episode's own draws seed the environment's: independent of who plays it.
        seed = None if deterministic else int(rngs[start.j].integers(2**32))
        obs[i], info = envs[i].reset(seed=seed) if start.snapshot is None else envs[i].restore(start.snapshot)
        playing[i] = {"j": start.j, "reward": start.reward, "max_x": max(start.max_x, int(info["x_pos"])),
                      "length": start.length, "action": start.action, "until": start.until}

    def draw(j: int, greedy: int | None) -> int:
        explore = rngs[j].random() < epsilons[j]
        return int(rngs[j].integers(n)) if explore else greedy

    def step(i: int, action: int):
        return envs[i].step(action)

    while pending or any(playing):
        for i in range(slots):
            if playing[i] is None and pending:
                begin(i, pending.popleft())
        active = [i for i in range(slots) if playing[i] is not None]
        greedy = {}
        if any(playing[i]["action"] is None and epsilons[playing[i]["j"]] < 1 for i in active):
            batch = np.zeros((_bucket(len(active), slots), *obs.shape[1:]), obs.dtype)
            batch[: len(active)] = obs[active]
            greedy = dict(zip(active, np.asarray(q_fn(params, batch)).argmax(axis=-1)[: len(active)].tolist()))
        lead = next((i for i in active if playing[i]["j"] == leader), None)
        if lead is not None:
            e, snapshot = playing[lead], None
            for j in list(followers):
                action = draw(j, greedy[lead])
                if action != greedy[lead]:  # it parts from the leader here, with this action
                    snapshot = snapshot or envs[lead].snapshot()
                    pending.append(Start(j, snapshot, e["reward"], e["max_x"], e["length"], action))
                    followers.remove(j)
        actions = []
        for i in active:
            e = playing[i]
            actions.append(e["action"] if e["action"] is not None else draw(e["j"], greedy.get(i)))
            e["action"] = None
        for i, (o, r, terminated, truncated, info) in zip(active, list((pool.map if pool else map)(step, active,
                                                                                                    actions))):
            e = playing[i]
            obs[i] = o
            e["reward"] += float(r)
            e["max_x"], e["length"] = max(e["max_x"], int(info["x_pos"])), e["length"] + 1
            cut = e["until"] is not None and e["length"] >= e["until"] and not (terminated or truncated)
            if terminated or truncated or cut:
                rows[e["j"]] = {"reward": e["reward"], "max_x_pos": e["max_x"], "flag_get": bool(info["flag_get"]),
                                "length": e["length"], **({"cut": cut} if e["until"] is not None else {})}
                playing[i] = None
                copies = 1
                if e["j"] == leader:  # who never parted played the leader's episode
                    for j in followers:
                        rows[j] = dict(rows[leader])
                    copies, followers = 1 + len(followers), []
                done, wins = done + copies, wins + copies * bool(info["flag_get"])
                if progress is not None:
                    progress(done, wins)
    return rows
