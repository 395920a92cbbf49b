"""The training loop of the paper's Algorithms 1 and 3, with exact resume.

Per agent step, as the paper's code: act epsilon-greedily, step the environment,
store the transition, then (once the buffer holds ``learning_starts`` transitions and
one batch) one update every ``train_every`` steps. Stops at ``episodes`` or
``total_steps``, whichever comes first, writing a checkpoint every
``checkpoint_every`` steps and at the end. Ctrl-C or SIGTERM stops at the next step
boundary with a checkpoint. The loop's own state lives in :class:`Progress`, saved
with every checkpoint, so a resumed run continues bit for bit on the CPU.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import numpy as np
from tensorboardX import SummaryWriter
from tqdm import tqdm

from jax_mario import checkpoint, rundir
from jax_mario.config import Config
from jax_mario.corridor import Corridor
from jax_mario.env import make_env
from jax_mario.exploration import make_policy, make_schedule
from jax_mario.learner import Batch, create_state, update, update_many
from jax_mario.frame_replay import FrameReplayBuffer
from jax_mario.replay import ReplayBuffer

METRICS = ("loss", "q_mean", "td_abs")


class TrainingError(Exception):
    """Training cannot go on (a non-finite loss); the last good checkpoint is kept."""


@dataclass
class Progress:
    """Everything the loop carries between steps, besides learner, replay and environment."""

    steps: int = 0
    episodes: int = 0
    updates: int = 0
    wall: float = 0.0  # seconds of training before this process
    csv_rows: int = 0
    recent_rewards: list = field(default_factory=list)  # last 100 episodes
    recent_wins: list = field(default_factory=list)
    # the episode under way
    actions: list = field(default_factory=list)
    reward: float = 0.0
    max_x: int = 0
    metrics: list = field(default_factory=list)  # (loss, q_mean, td_abs) per update, or per K updates
    episode_wall: float = 0.0


def make_environment(config: Config, render_mode: str | None = None):
    """The environment a config names: Mario as the paper plays it, or the CI corridor."""
    if config.env == "corridor":
        return Corridor(frame_stack=config.frame_stack, render_mode=render_mode)
    return make_env(config.world, config.stage, config.actions, config.reward, config.frame_skip,
                    config.frame_stack, config.stall_steps, render_mode)


def make_replay(config: Config, obs_shape: tuple[int, ...]):
    """The replay buffer a config names; ``auto`` stores frames once above 100,000 transitions."""
    kind = config.replay
    if kind == "auto":
        kind = "frames" if config.buffer_size > 100_000 else "stacks"
    cls = FrameReplayBuffer if kind == "frames" else ReplayBuffer
    return cls(config.buffer_size, obs_shape, config.seed, config.n_step, config.gamma)


def epsilon_at(config: Config, schedule, p: Progress) -> float:
    """The paper's schedule counts learning updates; the linear one counts agent steps."""
    return schedule(p.updates if config.epsilon_schedule == "paper" else p.steps)


class Trainer:
    """Owns a run's pieces; :meth:`run` trains until a budget is spent or a signal arrives."""

    def __init__(self, config: Config, run_dir: Path, resume: bool = False, progress_bar: bool = True):
        self.config, self.run_dir, self.progress_bar = config, Path(run_dir), progress_bar
        self.env = make_environment(config)
        key = jax.random.key(config.seed)
        init_key, self.act_key = jax.random.split(key)
        self.learner = create_state(init_key, int(self.env.action_space.n), config.variant, config.lr,
                                    config.gamma, config.target_every, config.huber_delta)
        self.replay = make_replay(config, self.env.observation_space.shape)
        self.act = make_policy(self.learner.apply_fn)
        self.schedule = make_schedule(config.epsilon_schedule, config.epsilon_start, config.epsilon_end,
                                      config.epsilon_decay, config.epsilon_steps)
        self.p = Progress()
        self.obs, _ = self.env.reset(seed=config.seed)
        self.replay.begin_episode(self.obs)
        if resume:
            self._restore()
        else:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            rundir.write_config(self.run_dir, config)
        self.log = rundir.EpisodeLog(self.run_dir, self.p.csv_rows if resume else None)
        self.tb = SummaryWriter(logdir=str(self.run_dir / "tb"))
        self.stop_signal = None
        self._nonfinite = False

    # -- checkpoints ------------------------------------------------------------------------

    def _restore(self) -> None:
        loaded = checkpoint.load_checkpoint(self.run_dir, self.learner, self.replay)
        self.learner = loaded["learner"]
        self.p = Progress(**loaded["progress"])
        # Replay the episode under way: the emulator is deterministic, so this rebuilds
        # its exact state, stack and reward trackers included. (The replay buffer, its
        # n-step window included, came back from the checkpoint.)
        self.obs, _ = self.env.reset(seed=self.config.seed)
        for a in self.p.actions:
            self.obs, *_ = self.env.step(a)
        saved = loaded["arrays"].get("obs")
        if saved is not None and not np.array_equal(saved, self.obs):
            raise checkpoint.CheckpointError(
                f"{self.run_dir}/checkpoint: replaying the episode under way did not reproduce its observation "
                "(another emulator version?)")

    def _finite(self) -> bool:
        """Bring the episode's metrics to the host as rows of floats (one per update); all finite?"""
        rows = []
        for m in jax.device_get(self.p.metrics):
            rows.extend(np.stack([np.atleast_1d(x) for x in m], axis=1).astype(float).tolist())
        self.p.metrics = rows
        return all(math.isfinite(x) for m in rows for x in m)

    def save(self) -> None:
        """Checkpoint and params export, unless the loss went non-finite since the last one."""
        if not self._finite():
            self._nonfinite = True
            return
        self.p.wall = self._wall()
        checkpoint.save_checkpoint(self.run_dir, self.p.steps, self.learner, self.replay,
                                   dataclasses.asdict(self.p), {"obs": self.obs})
        checkpoint.save_params(self.run_dir / "params.msgpack", self.learner.params)

    def _wall(self) -> float:
        return self._wall0 + time.perf_counter() - self._t0

    # -- the loop ---------------------------------------------------------------------------

    def _budget_left(self) -> bool:
        c, p = self.config, self.p
        return p.episodes < c.episodes and (c.total_steps is None or p.steps < c.total_steps)

    def step(self) -> None:
        """One agent step of the paper's loop, and one update when it is due."""
        c, p = self.config, self.p
        epsilon = epsilon_at(c, self.schedule, p)
        key = jax.random.fold_in(self.act_key, p.steps)
        action = int(self.act(self.learner.params, self.obs[None], epsilon, key)[0])
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        # Only a real end (death, flag) stops bootstrapping; a truncated state still has a value.
        self.replay.record(action, reward, next_obs, terminated, truncated)
        p.steps += 1
        p.actions.append(action)
        p.reward += reward
        p.max_x = max(p.max_x, int(info["x_pos"]))
        k = c.updates_per_call
        if len(self.replay) >= max(c.learning_starts, c.batch_size) and p.steps % (c.train_every * k) == 0:
            if k == 1:
                self.learner, m = update(self.learner, self.replay.sample(c.batch_size))
            else:
                batches = [self.replay.sample(c.batch_size) for _ in range(k)]
                self.learner, m = update_many(self.learner, Batch(*(np.stack(x) for x in zip(*batches))))
            p.metrics.append(tuple(m[name] for name in METRICS))
            p.updates += k
        self.obs = next_obs
        if terminated or truncated:
            self._end_episode(info, epsilon)

    def _end_episode(self, info: dict, epsilon: float) -> None:
        p = self.p
        if not self._finite():
            self._nonfinite = True
            return
        now = self._wall()
        seconds = now - p.episode_wall
        means = np.mean(p.metrics, axis=0) if p.metrics else [float("nan")] * len(METRICS)
        p.episodes += 1
        flag = bool(info["flag_get"])
        row = {"episode": p.episodes, "agent_steps": p.steps, "wall_seconds": round(now, 3),
               "reward": p.reward, "max_x_pos": p.max_x, "end_x_pos": int(info["x_pos"]), "flag_get": int(flag),
               "length": len(p.actions), "epsilon": epsilon, "mean_loss": float(means[0]),
               "mean_q": float(means[1]), "mean_abs_td": float(means[2]),
               "steps_per_s": round(len(p.actions) / max(seconds, 1e-9), 2)}
        self.log.write(row)
        p.csv_rows += 1
        for name in rundir.CSV_COLUMNS[3:]:
            if math.isfinite(row[name]):  # no loss before learning starts
                self.tb.add_scalar(f"episode/{name}", row[name], p.steps)
        p.recent_rewards = (p.recent_rewards + [p.reward])[-100:]
        p.recent_wins = (p.recent_wins + [int(flag)])[-100:]
        p.actions, p.reward, p.max_x, p.metrics, p.episode_wall = [], 0.0, 0, [], now
        self.obs, _ = self.env.reset()
        self.replay.begin_episode(self.obs)

    def _on_signal(self, signum, frame) -> None:
        self.stop_signal = signal.Signals(signum).name
        # A second signal is not caught again: it interrupts as usual.
        signal.signal(signum, signal.SIG_DFL)

    def run(self) -> int:
        """Train; return the process exit code (0 done or interrupted, 1 on a non-finite loss)."""
        c, p = self.config, self.p
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self._t0, self._wall0 = time.perf_counter(), p.wall
        bar = tqdm(total=c.episodes, initial=p.episodes, unit="ep", disable=not self.progress_bar,
                   dynamic_ncols=True, file=sys.stderr)
        last_bar = (time.perf_counter(), p.steps, p.episodes)
        try:
            while self._budget_left() and self.stop_signal is None and not self._nonfinite:
                self.step()
                if p.steps % c.checkpoint_every == 0:
                    self.save()
                if p.episodes != last_bar[2]:
                    t = time.perf_counter()
                    bar.update(p.episodes - last_bar[2])
                    bar.set_postfix(steps=p.steps, sps=f"{(p.steps - last_bar[1]) / (t - last_bar[0]):.0f}",
                                    R100=f"{np.mean(p.recent_rewards):.0f}",
                                    win100=f"{100 * np.mean(p.recent_wins):.0f}%",
                                    eps=f"{epsilon_at(c, self.schedule, p):.3f}")
                    last_bar = (t, p.steps, p.episodes)
            if not self._nonfinite:
                self.save()
            if self._nonfinite:
                print(f"error: the loss became NaN or infinite by agent step {p.steps}; stopped. The last good "
                      f"checkpoint in {self.run_dir / 'checkpoint'} is kept.", file=sys.stderr)
                return 1
        finally:
            bar.close()
            self.log.close()
            self.tb.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
        if self.stop_signal is not None:
            print(f"{self.stop_signal}: stopped at agent step {p.steps} (episode {p.episodes}) with a checkpoint. "
                  f"Resume with: python bin/train.py --resume {self.run_dir}", file=sys.stderr)
        else:
            print(f"done: {p.episodes} episodes, {p.steps} agent steps, {p.updates} updates in "
                  f"{self.p.wall:.0f} s; params in {self.run_dir / 'params.msgpack'}", file=sys.stderr)
        return 0
