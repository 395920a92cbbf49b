"""The training loop of the paper's Algorithms 1 and 3, with exact resume: the Trainer runs an Agent
(jax_mario.training.agent) over the environments, as Dopamine's Runner runs its agent.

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
saved with every checkpoint, so a resumed run continues bit for bit on the CPU. The Trainer says
nothing to the user: :meth:`Trainer.run` returns an :class:`Outcome`, which the command line words.
"""

from __future__ import annotations

import dataclasses
import functools
import signal
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
from tensorboardX import SummaryWriter

from jax_mario.config import Config
from jax_mario.envs import sticky
from jax_mario.envs.actors import ActorError, make_actors
from jax_mario.storage import checkpoint, rundir
from jax_mario.storage.files import FileError
from jax_mario.training.agent import Agent
from jax_mario.training.build import (
    demo_cache,
    make_demo,
    make_demo_schedule,
    make_environment,
    make_replay,
    make_starts,
)
from jax_mario.training.evaluation import make_evaluation
from jax_mario.training.progress_bar import ProgressBar
from jax_mario.training.state import Episode, Progress, episode_row
from jax_mario.training.warm_start import file_digest, load_init_params


class Outcome(NamedTuple):
    """How a run ended: ``done`` (its budget spent), ``signal`` (SIGINT or SIGTERM, with a checkpoint),
    ``nonfinite`` (the loss went NaN or infinite; the last good checkpoint kept), ``actor`` (an
    environment's process died; checkpointed) or ``file`` (a checkpoint could not be written; the
    previous one kept). ``detail`` names the signal or the error."""

    reason: str
    steps: int
    episodes: int
    updates: int
    wall: float
    detail: str = ""

    @property
    def exit_code(self) -> int:
        """0 done or stopped by a signal with a checkpoint, 1 a run-time error."""
        return 0 if self.reason in ("done", "signal") else 1


class Trainer:
    """Owns a run's pieces; :meth:`run` trains until a budget is spent or a signal arrives. ``say``
    takes the one line on the demonstration found (default: stderr)."""

    def __init__(self, config: Config, run_dir: Path, resume: bool = False, progress_bar: bool = True,
                 preset: str | None = None, say=None):
        self.config, self.run_dir, self.progress_bar = config, Path(run_dir), progress_bar
        probe = make_environment(config)  # the spaces, before the actors exist (they may be subprocesses)
        num_actions, obs_shape = int(probe.action_space.n), probe.observation_space.shape
        self.num_actions = num_actions
        self.level_start_x = int(probe.reset(seed=config.seed)[1]["x_pos"])  # where from-start episodes begin
        probe.close()
        # A fine-tune's params, read before anything is built or written (a resume has them in its checkpoint).
        init = load_init_params(config, num_actions) if config.init_params and not resume else None
        self.demo = make_demo(config, demo_cache(self.run_dir), say or (lambda m: print(m, file=sys.stderr)))
        self.agent = Agent(config, num_actions, make_replay(config, obs_shape, self.demo))
        if init is not None:
            self.agent.start_from(init)
        self.actors = make_actors(config.actors, functools.partial(make_environment, config), config.num_envs,
                                  obs_shape)
        self.restarts = make_starts(config, self.demo, num_actions)
        self.demo_schedule = make_demo_schedule(config)
        try:
            self.p = Progress(envs=[Episode(start_x_pos=self.level_start_x) for _ in range(config.num_envs)])
            self.obs = self.actors.reset(seed=config.seed)
            if resume:
                self._restore()
            else:
                self.run_dir.mkdir(parents=True, exist_ok=True)
                rundir.write_config(self.run_dir, config, preset,  # the preset's name, if any, too
                                    {"init_params_sha256": file_digest(config.init_params)} if init else None)
                for i, obs in enumerate(self.obs):
                    self.agent.begin_episode(obs, stream=i)
        except BaseException:
            self.actors.close()
            raise
        self.log = rundir.episode_log(self.run_dir, self.p.csv_rows if resume else None)
        self.evaluation = make_evaluation(config, self.run_dir, self.agent.learner.apply_fn,
                                          self.p.evaluations if resume else None)
        self.tb = SummaryWriter(logdir=str(self.run_dir / "tb"))
        self.stop_signal = None
        self._nonfinite = False
        self._t0, self._wall0 = time.perf_counter(), self.p.wall

    @property
    def replay(self):
        return self.agent.replay

    @property
    def learner(self):
        return self.agent.learner

    # -- checkpoints ------------------------------------------------------------------------

    def _restore(self) -> None:
        c = self.config
        loaded = checkpoint.load_checkpoint(self.run_dir, self.agent.learner, self.agent.replay)
        self.agent.restore(loaded["learner"], loaded["acting"])
        self.p = Progress.from_dict(loaded["progress"])
        if len(self.p.envs) != c.num_envs:
            raise FileError(
                f"{self.run_dir}/checkpoint: holds {len(self.p.envs)} environments' episodes, the config {c.num_envs}")
        try:
            self.restarts.load_state(self.p.restarts)
        except (ValueError, KeyError, TypeError) as e:
            raise FileError(f"{self.run_dir}/checkpoint: the restarts archive does not match: {e}")
        # Rebuild each episode under way, from the level start through the archived path it
        # began from, if any; the replay buffer, each stream's n-step window included, came
        # back from the checkpoint.
        self.obs = np.stack([self.actors.replay(i, c.seed, self.restarts.path(i) + e.actions)
                             for i, e in enumerate(self.p.envs)])
        saved = loaded["arrays"].get("obs")
        if saved is not None and (saved.size != self.obs.size or
                                  not np.array_equal(saved.reshape(self.obs.shape), self.obs)):
            raise FileError(
                f"{self.run_dir}/checkpoint: replaying the episodes under way did not reproduce their observations "
                "(another emulator version?)")

    def _finite(self) -> bool:
        """The updates' metrics since the last time, added to every episode under way (each saw those
        updates); all finite?"""
        rows, finite = self.agent.drain_metrics()
        for e in self.p.envs:
            e.metrics.extend(rows)
        return finite

    def save(self) -> None:
        """Checkpoint and params export, unless the loss went non-finite since the last one."""
        if not self._finite():
            self._nonfinite = True
            return
        self.p.wall = self._wall()
        self.p.restarts = self.restarts.state()
        self.p.evaluations = self.evaluation.state()
        checkpoint.save_checkpoint(self.run_dir, self.p.steps, self.agent.learner, self.agent.replay,
                                   dataclasses.asdict(self.p), {"obs": self.obs}, self.agent.acting_params())
        exports = {"params.msgpack": self.agent.learner.params, rundir.AVERAGE: self.agent.average_params()}
        for name, params in exports.items():
            if params is None:
                continue
            try:
                checkpoint.save_params(self.run_dir / name, params)
            except OSError as e:
                raise FileError(f"{self.run_dir / name}: cannot write ({e.strerror}); the checkpoint is complete") from None

    def _wall(self) -> float:
        return self._wall0 + time.perf_counter() - self._t0

    # -- the loop ---------------------------------------------------------------------------

    def _budget_left(self) -> bool:
        c, p = self.config, self.p
        return p.episodes < c.episodes and (c.total_steps is None or p.steps < c.total_steps)

    def step(self) -> None:
        """One agent step of every environment, and the updates that fall due."""
        c, p, agent = self.config, self.p, self.agent
        epsilon = agent.epsilon(p.updates, p.steps)
        actions = agent.act(self.obs, epsilon, p.steps)
        # The replay keeps the chosen action, the episode the executed one (what a resume replays).
        executed = sticky.executed(actions, [e.actions[-1] if e.actions else None for e in p.envs],
                                   c.train_sticky, c.train_sticky_at, c.seed, p.steps, self.num_actions, c.frame_skip)
        next_obs, obs, rewards, terminated, truncated, infos = self.actors.step(executed)
        for i, e in enumerate(p.envs):
            agent.observe(int(actions[i]), float(rewards[i]), next_obs[i], bool(terminated[i]), bool(truncated[i]),
                          stream=i)
            e.take(executed[i], rewards[i], infos[i]["x_pos"])
            self.restarts.after_step(self.actors, i, e.actions, int(infos[i]["x_pos"]),
                                     bool(terminated[i] or truncated[i]), bool(infos[i].get("flag_get")))
        before = p.steps
        p.steps += len(p.envs)
        self.demo_schedule.apply(agent.replay, p.steps, self.evaluation.first_clear)
        p.updates += agent.learn(before, p.steps)
        self.obs = obs
        for i in np.flatnonzero(terminated | truncated):
            if not self._end_episode(int(i), infos[i], epsilon):
                return
            self._begin_episode(int(i))

    def _begin_episode(self, i: int) -> None:
        """Environment i's next episode: at the level start (the actors reset it), or, with
        frontier or backward restarts, maybe from a state further in."""
        start = self.restarts.start(self.actors, i)
        x = self.level_start_x
        if start is not None:
            self.obs[i], info = start
            x = int(info["x_pos"])
        self.p.envs[i] = Episode(wall=self._wall(), start_x_pos=x, restarted=start is not None)
        self.agent.begin_episode(self.obs[i], stream=i)

    def _evaluate_if_due(self, before: int) -> None:
        """Evaluation during training (jax_mario.training.evaluation), when agent steps ``before`` -> now reach it."""
        if not self.evaluation.due(before, self.p.steps):
            return
        row = self.evaluation.evaluate(self.agent.learner.params, self.p.steps, self.p.episodes, self._wall(), self.tb)
        self.evaluation.keep_average(self.agent.average_params(), self.p.steps)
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

    def pretrain(self) -> float | None:
        """DQfD's pre-training on the demonstration, due once, before a run's first step; its last loss,
        or None when not due (no demonstration, none asked, or done already)."""
        c, p = self.config, self.p
        if self.demo is None or not c.demo_pretrain or not p.steps == p.updates == 0:
            return None
        loss = self.agent.pretrain()
        p.updates = c.demo_pretrain
        return loss

    def _outcome(self, reason: str, detail: str = "") -> Outcome:
        p = self.p
        return Outcome(reason, p.steps, p.episodes, p.updates, self.p.wall, detail)

    def run(self) -> Outcome:
        """Train until the budget is spent, a signal arrives or something fails; how it ended."""
        c, p = self.config, self.p
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self._t0, self._wall0 = time.perf_counter(), p.wall
        bar = ProgressBar(c.total_steps, c.episodes, p, self.progress_bar)
        failure, saved = None, None
        self.pretrain()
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
                bar.update(p, self.agent.epsilon(p.updates, p.steps), self.evaluation.last)
            if not self._nonfinite and saved != p.steps:  # not twice when the interval divides the budget
                self.save()
        except FileError as e:  # a full disk: the previous checkpoint kept
            return self._outcome("file", str(e))
        finally:
            bar.close(p)
            self.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
        if self._nonfinite:
            return self._outcome("nonfinite")
        if failure is not None:
            return self._outcome("actor", str(failure))
        if self.stop_signal is not None:
            return self._outcome("signal", self.stop_signal)
        return self._outcome("done")
