"""The training loop of the paper's Algorithms 1 and 3, with exact resume.

Per agent step, as the paper's code: act epsilon-greedily, step the environment,
store the transition, then (once the buffer holds ``learning_starts`` transitions and
one batch) one update every ``train_every`` steps. With ``num_envs`` N, one loop step
acts for N environments at once (one batched forward pass) and counts N agent steps.

The ``sequential`` loop is the paper's order, each action from the params of every
update so far. The ``overlapped`` loop (the default) acts on the params as they were
before the latest update call, so the update just dispatched (JAX dispatch is
asynchronous) runs while the environments step. Both are deterministic.

Stops at ``episodes`` or ``total_steps``, whichever comes first, writing a checkpoint
every ``checkpoint_every`` agent steps and at the end. Ctrl-C or SIGTERM stops at the
next step boundary with a checkpoint. The loop's own state (:class:`Progress`) is
saved with every checkpoint, so a resumed run continues bit for bit on the CPU.
"""

from __future__ import annotations

import dataclasses
import functools
import signal
import sys
import time
from pathlib import Path

import jax
import numpy as np
from tensorboardX import SummaryWriter

from jax_mario.storage import checkpoint, rundir
from jax_mario.envs.actors import ActorError, make_actors
from jax_mario.training.build import demo_cache, make_demo, make_environment, make_replay, make_starts
from jax_mario.config import Config
from jax_mario.training.evaluation import make_evaluation
from jax_mario.training.devices import acting_device, reserve_acting_device  # noqa: F401 (bin/ and tests import it here)
from jax_mario.learner.policy import make_stepped_policy
from jax_mario.replay.batch import stack
from jax_mario.learner.updates import create_state, pretrain, update, update_many
from jax_mario.training.state import METRICS, Episode, Progress, all_finite, episode_row, metric_rows
from jax_mario.training.progress_bar import ProgressBar
from jax_mario.learner.schedules import epsilon_at, make_schedule
from jax_mario.envs.sticky import sticky


def make_learner(config: Config, key, num_actions: int):
    """A fresh learner state with a config's settings (the margin loss only with a demonstration)."""
    return create_state(key, num_actions, config.variant, config.lr, config.gamma, config.target_every,
                        config.huber_delta, dueling=config.dueling, margin=config.demo_margin,
                        margin_weight=config.demo_margin_weight if config.demo != "none" else 0.0)


class Trainer:
    """Owns a run's pieces; :meth:`run` trains until a budget is spent or a signal arrives."""

    def __init__(self, config: Config, run_dir: Path, resume: bool = False, progress_bar: bool = True,
                 preset: str | None = None):
        self.config, self.run_dir, self.progress_bar = config, Path(run_dir), progress_bar
        probe = make_environment(config)  # the spaces, before the actors exist (they may be subprocesses)
        num_actions, obs_shape = int(probe.action_space.n), probe.observation_space.shape
        self.level_start_x = int(probe.reset(seed=config.seed)[1]["x_pos"])  # where from-start episodes begin
        probe.close()
        key = jax.random.key(config.seed)
        init_key, act_key = jax.random.split(key)
        self.learner = make_learner(config, init_key, num_actions)
        self.act_device = acting_device(config.loop)
        self.act_key = jax.device_put(act_key, self.act_device)
        self.acting = jax.device_put(self.learner.params, self.act_device)  # what the actors act on
        self.demo = make_demo(config, demo_cache(self.run_dir), lambda m: print(m, file=sys.stderr))
        self.replay = make_replay(config, obs_shape, self.demo)
        self.act = make_stepped_policy(self.learner.apply_fn)
        self.schedule = make_schedule(config.epsilon_schedule, config.epsilon_start, config.epsilon_end,
                                      config.epsilon_decay, config.epsilon_steps)
        self.actors = make_actors(config.actors, functools.partial(make_environment, config), config.num_envs,
                                  obs_shape)
        self.restarts = make_starts(config, self.demo)
        try:
            self.p = Progress(envs=[Episode(start_x_pos=self.level_start_x) for _ in range(config.num_envs)])
            self.obs = self.actors.reset(seed=config.seed)
            if resume:
                self._restore()
            else:
                self.run_dir.mkdir(parents=True, exist_ok=True)
                rundir.write_config(self.run_dir, config, preset)  # the preset's name, if any, too
                for i, obs in enumerate(self.obs):
                    self.replay.begin_episode(obs, stream=i)
        except BaseException:
            self.actors.close()
            raise
        self.log = rundir.episode_log(self.run_dir, self.p.csv_rows if resume else None)
        self.evaluation = make_evaluation(config, self.run_dir, self.learner.apply_fn,
                                          self.p.evaluations if resume else None)
        self.tb = SummaryWriter(logdir=str(self.run_dir / "tb"))
        self.stop_signal = None
        self._nonfinite = False
        self._pending = []  # metrics of the update calls not yet brought to the host
        self._t0, self._wall0 = time.perf_counter(), self.p.wall

    # -- checkpoints ------------------------------------------------------------------------

    def _restore(self) -> None:
        c = self.config
        loaded = checkpoint.load_checkpoint(self.run_dir, self.learner, self.replay)
        self.learner = loaded["learner"]
        acting = self.learner.params if loaded["acting"] is None else loaded["acting"]
        self.acting = jax.device_put(acting, self.act_device)
        self.p = Progress.from_dict(loaded["progress"])
        if len(self.p.envs) != c.num_envs:
            raise checkpoint.CheckpointError(
                f"{self.run_dir}/checkpoint: holds {len(self.p.envs)} environments' episodes, the config {c.num_envs}")
        try:
            self.restarts.load_state(self.p.restarts)
        except (ValueError, KeyError, TypeError) as e:
            raise checkpoint.CheckpointError(f"{self.run_dir}/checkpoint: the restarts archive does not match: {e}")
        # Rebuild each episode under way, from the level start through the archived path it
        # began from, if any; the replay buffer, each stream's n-step window included, came
        # back from the checkpoint.
        self.obs = np.stack([self.actors.replay(i, c.seed, self.restarts.path(i) + e.actions)
                             for i, e in enumerate(self.p.envs)])
        saved = loaded["arrays"].get("obs")
        if saved is not None and (saved.size != self.obs.size or
                                  not np.array_equal(saved.reshape(self.obs.shape), self.obs)):
            raise checkpoint.CheckpointError(
                f"{self.run_dir}/checkpoint: replaying the episodes under way did not reproduce their observations "
                "(another emulator version?)")

    def _finite(self) -> bool:
        """Bring the metrics of the calls since the last time to the host, as rows of floats (one
        per update) added to every episode under way (each saw those updates); all finite?"""
        rows = metric_rows(self._pending)
        self._pending = []
        for e in self.p.envs:
            e.metrics.extend(rows)
        return all_finite(rows)

    def save(self) -> None:
        """Checkpoint and params export, unless the loss went non-finite since the last one."""
        if not self._finite():
            self._nonfinite = True
            return
        self.p.wall = self._wall()
        self.p.restarts = self.restarts.state()
        self.p.evaluations = self.evaluation.state()
        acting = self.acting if self.config.loop == "overlapped" else None
        checkpoint.save_checkpoint(self.run_dir, self.p.steps, self.learner, self.replay,
                                   dataclasses.asdict(self.p), {"obs": self.obs}, acting)
        try:
            checkpoint.save_params(self.run_dir / "params.msgpack", self.learner.params)
        except OSError as e:
            raise checkpoint.CheckpointError(f"{self.run_dir / 'params.msgpack'}: cannot write ({e.strerror}); "
                                             "the checkpoint is complete") from None

    def _wall(self) -> float:
        return self._wall0 + time.perf_counter() - self._t0

    # -- the loop ---------------------------------------------------------------------------

    def _budget_left(self) -> bool:
        c, p = self.config, self.p
        return p.episodes < c.episodes and (c.total_steps is None or p.steps < c.total_steps)

    def step(self) -> None:
        """One agent step of every environment, and the updates that fall due."""
        c, p = self.config, self.p
        epsilon = epsilon_at(c.epsilon_schedule, self.schedule, p.updates, p.steps)
        actions = np.asarray(self.act(self.acting, self.obs, epsilon, self.act_key, p.steps))
        # The replay keeps the chosen action, the episode the executed one (what a resume replays).
        executed = sticky(actions, [e.actions[-1] if e.actions else None for e in p.envs], c.train_sticky,
                          c.seed, p.steps)
        next_obs, obs, rewards, terminated, truncated, infos = self.actors.step(executed)
        for i, e in enumerate(p.envs):
            # Only a real end (death, flag) stops bootstrapping; a truncated state still has a value.
            self.replay.record(int(actions[i]), float(rewards[i]), next_obs[i], bool(terminated[i]),
                               bool(truncated[i]), stream=i)
            e.take(executed[i], rewards[i], infos[i]["x_pos"])
            self.restarts.after_step(self.actors, i, e.actions, int(infos[i]["x_pos"]),
                                     bool(terminated[i] or truncated[i]), bool(infos[i].get("flag_get")))
        before = p.steps
        p.steps += len(p.envs)
        self._learn(before)
        self.obs = obs
        for i in np.flatnonzero(terminated | truncated):
            if not self._end_episode(int(i), infos[i], epsilon):
                return
            self._begin_episode(int(i))

    def _begin_episode(self, i: int) -> None:
        """Environment i's next episode: at the level start (the actors reset it), or, with
        frontier restarts, maybe from an archived cell."""
        start = self.restarts.start(self.actors, i)
        x = self.level_start_x
        if start is not None:
            self.obs[i], info = start
            x = int(info["x_pos"])
        self.p.envs[i] = Episode(wall=self._wall(), start_x_pos=x, restarted=start is not None)
        self.replay.begin_episode(self.obs[i], stream=i)

    def _learn(self, before: int) -> None:
        """The update calls due between agent steps ``before`` and now: one per train_every x K steps."""
        c, p = self.config, self.p
        period = c.train_every * c.updates_per_call
        calls = p.steps // period - before // period
        if calls == 0 or len(self.replay) < max(c.learning_starts, c.batch_size):
            return
        if c.loop == "overlapped":
            # Finished by now, or nearly: this call was dispatched a period ago.
            self.acting = jax.device_put(self.learner.params, self.act_device)
        k = c.updates_per_call
        for _ in range(calls):
            if k == 1:
                self.learner, m = update(self.learner, self.replay.sample(c.batch_size))
            else:
                self.learner, m = update_many(self.learner, stack([self.replay.sample(c.batch_size) for _ in range(k)]))
            # Each sample's |TD error|: prioritized replay writes them before its next draw, uniform ignores them.
            self.replay.update_priorities(m["abs_td"])
            p.updates += k
            self._pending.append(tuple(m[name] for name in METRICS))  # on the device until _finite
        if c.loop == "sequential":
            self.acting = self.learner.params  # on the learner's device already

    def _evaluate_if_due(self, before: int) -> None:
        """Evaluation during training (jax_mario.training.evaluation), when agent steps ``before`` -> now reach it."""
        if not self.evaluation.due(before, self.p.steps):
            return
        row = self.evaluation.evaluate(self.learner.params, self.p.steps, self.p.episodes, self._wall(), self.tb)
        for e in self.p.envs:  # the pause is not the episodes' own time: their steps/s leave it out
            e.wall += row["eval_seconds"]

    def _end_episode(self, i: int, info: dict, epsilon: float) -> bool:
        """Log environment i's finished episode; False if the loss went non-finite (the run stops)."""
        p = self.p
        if not self._finite():
            self._nonfinite = True
            return False
        now = self._wall()
        p.episodes += 1
        e = p.envs[i]
        row = episode_row(p, e, info, epsilon, now)
        self.log.write(row)
        p.csv_rows += 1
        for name in rundir.CSV_COLUMNS[3:]:
            if np.isfinite(row[name]):  # no loss before learning starts
                self.tb.add_scalar(f"episode/{name}", row[name], p.steps)
        if not e.restarted:  # a restarted episode's flag is not a win, nor its reward comparable
            p.recent_rewards = (p.recent_rewards + [e.reward])[-100:]
            p.recent_wins = (p.recent_wins + [row["flag_get"]])[-100:]
        return True

    def close(self) -> None:
        """Close the episode log, TensorBoard writer and environments (:meth:`run` does, when it ends)."""
        self.log.close()
        self.evaluation.close()
        try:
            self.tb.close()
        except OSError:  # a full disk: the events are lost, the checkpoint and episodes.csv are what count
            pass
        self.actors.close()

    def _on_signal(self, signum, frame) -> None:
        self.stop_signal = signal.Signals(signum).name
        # A second signal is not caught again: it interrupts as usual.
        signal.signal(signum, signal.SIG_DFL)

    def run(self) -> int:
        """Train; return the process exit code (0 done or interrupted, 1 on a non-finite loss)."""
        c, p = self.config, self.p
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self._t0, self._wall0 = time.perf_counter(), p.wall
        bar = ProgressBar(c.total_steps, c.episodes, p, self.progress_bar)
        failure, saved = None, None
        if self.demo is not None and c.demo_pretrain and p.steps == p.updates == 0:
            self.learner, loss = pretrain(self.learner, self.replay.sample_store, c.batch_size, c.demo_pretrain)
            p.updates = c.demo_pretrain
            self.acting = jax.device_put(self.learner.params, self.act_device)
            print(f"pre-trained {c.demo_pretrain} updates on the demonstration: loss {loss:.4f}", file=sys.stderr)
        try:
            while self._budget_left() and self.stop_signal is None and not self._nonfinite:
                before = p.steps
                try:
                    self.step()
                except ActorError as e:
                    # Nothing of the failed step was applied: checkpoint the last full one.
                    failure = e
                    break
                self._evaluate_if_due(before)
                if p.steps // c.checkpoint_every > before // c.checkpoint_every:
                    self.save()
                    saved = p.steps
                bar.update(p, epsilon_at(c.epsilon_schedule, self.schedule, p.updates, p.steps), self.evaluation.last)
            if not self._nonfinite and saved != p.steps:  # not twice when the interval divides the budget
                self.save()
            if self._nonfinite:
                print(f"error: the loss became NaN or infinite by agent step {p.steps}; stopped. The last good "
                      f"checkpoint in {self.run_dir / 'checkpoint'} is kept.", file=sys.stderr)
                return 1
            if failure is not None:
                print(f"error: {failure} at agent step {p.steps}; stopped with a checkpoint. Resume with: "
                      f"python bin/train.py --resume {self.run_dir}", file=sys.stderr)
                return 1
        except checkpoint.CheckpointError as e:  # a full disk: one line, the previous checkpoint kept
            print(f"error: {e}. Free space, then resume with: python bin/train.py --resume {self.run_dir}",
                  file=sys.stderr)
            return 1
        finally:
            bar.close(p)
            self.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
        if self.stop_signal is not None:
            print(f"{self.stop_signal}: stopped at agent step {p.steps} (episode {p.episodes}) with a checkpoint. "
                  f"Resume with: python bin/train.py --resume {self.run_dir}", file=sys.stderr)
        else:
            print(f"done: {p.episodes} episodes, {p.steps} agent steps, {p.updates} updates in "
                  f"{self.p.wall:.0f} s; params in {self.run_dir / 'params.msgpack'}", file=sys.stderr)
        return 0
