"""The agent: acting and learning, as Dopamine's DQNAgent is, over the pure learner (jax_mario.learner).

It owns the learner state, the params the actors act on (on a device of their own in the
overlapped loop), the replay memory and the epsilon schedule. The Trainer (jax_mario.training.trainer)
owns the loop over steps and episodes and calls, per agent step of N environments:

- :meth:`act` the epsilon-greedy actions of one batched forward pass (the paper's section 3.7);
- :meth:`observe` each environment's transition into replay (Algorithm 1, "store transition");
- :meth:`learn` the update calls that fall due: one every ``train_every`` x K agent steps, K updates
  a call (Algorithm 1's update, with the device swap of the overlapped loop);
- :meth:`begin_episode` at each environment's new episode, and :meth:`drain_metrics` to bring the
  updates' metrics to the host and see whether they stayed finite.

Nothing here touches the environments, the logs or the checkpoints' files.
"""

from __future__ import annotations

import jax
import numpy as np

from jax_mario.config import Config
from jax_mario.learner.networks import FEATURES
from jax_mario.learner.policy import make_stepped_policy
from jax_mario.learner.schedules import epsilon_at, make_schedule
from jax_mario.learner.updates import create_state, pretrain, update, update_many
from jax_mario.replay.batch import stack
from jax_mario.training.devices import acting_device
from jax_mario.training.state import METRICS, all_finite, metric_rows
from jax_mario.training.warm_start import warm_started


def make_learner(config: Config, key, num_actions: int):
    """A fresh learner state with a config's settings (the margin loss only with a demonstration)."""
    return create_state(key, num_actions, config.variant, config.lr, config.gamma, config.target_every,
                        config.huber_delta, dueling=config.dueling, margin=config.demo_margin,
                        margin_weight=config.demo_margin_weight if config.demo != "none" else 0.0,
                        features=FEATURES[config.network], shift=config.augment_shift, shift_seed=config.seed,
                        target_epsilon=config.target_epsilon, average_updates=config.average_updates)


def agent_keys(config: Config):
    """The keys an Agent of ``config`` draws its initial params and its actions from (its seed)."""
    return jax.random.split(jax.random.key(config.seed))


def initial_params(config: Config, num_actions: int):
    """The params an Agent of ``config`` starts from, before any update."""
    return make_learner(config, agent_keys(config)[0], num_actions).params


class Agent:
    """Acting and learning for a config; ``replay`` is the memory it learns from (built by the caller)."""

    def __init__(self, config: Config, num_actions: int, replay):
        self.config, self.replay = config, replay
        init_key, act_key = agent_keys(config)
        self.learner = make_learner(config, init_key, num_actions)
        self.act_device = acting_device(config.loop)
        self.act_key = jax.device_put(act_key, self.act_device)
        self.acting = jax.device_put(self.learner.params, self.act_device)  # what the actors act on
        self.policy = make_stepped_policy(self.learner.apply_fn)
        self.schedule = make_schedule(config.epsilon_schedule, config.epsilon_start, config.epsilon_end,
                                      config.epsilon_decay, config.epsilon_steps)
        self._pending = []  # metrics of the update calls not yet brought to the host

    def start_from(self, params) -> None:
        """A fine-tune (``--init-params``): learn from and act on ``params`` instead of the seed's draw."""
        self.learner = warm_started(self.learner, params)
        self.acting = jax.device_put(self.learner.params, self.act_device)

    # -- acting ---------------------------------------------------------------------------------

    def epsilon(self, updates: int, steps: int) -> float:
        """Exploration after ``updates`` updates and ``steps`` agent steps (the config's schedule)."""
        return epsilon_at(self.config.epsilon_schedule, self.schedule, updates, steps)

    def act(self, obs: np.ndarray, epsilon: float, steps: int) -> np.ndarray:
        """Epsilon-greedy actions (N,) for the N stacks ``obs``; the draws are a function of ``steps``."""
        return np.asarray(self.policy(self.acting, obs, epsilon, self.act_key, steps))

    # -- experience -------------------------------------------------------------------------------

    def begin_episode(self, obs: np.ndarray, stream: int) -> None:
        self.replay.begin_episode(obs, stream=stream)

    def observe(self, action: int, reward: float, next_obs: np.ndarray, terminated: bool, truncated: bool,
                stream: int) -> None:
        """One transition of environment ``stream``: only a real end (death, flag) stops bootstrapping;
        a truncated state still has a value."""
        self.replay.record(action, reward, next_obs, terminated, truncated, stream=stream)

    # -- learning ---------------------------------------------------------------------------------

    def pretrain(self) -> float:
        """DQfD's pre-training (Hester et al. 2018): ``demo_pretrain`` updates on the demonstration's
        store alone; the actors then act on the pre-trained params. The last update's loss."""
        c = self.config
        self.learner, loss = pretrain(self.learner, self.replay.sample_store, c.batch_size, c.demo_pretrain)
        self.acting = jax.device_put(self.learner.params, self.act_device)
        return loss

    def learn(self, before: int, steps: int) -> int:
        """The update calls due between agent steps ``before`` and ``steps``; the updates made."""
        c = self.config
        period = c.train_every * c.updates_per_call
        calls = steps // period - before // period
        if calls == 0 or len(self.replay) < max(c.learning_starts, c.batch_size):
            return 0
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
            self._pending.append(tuple(m[name] for name in METRICS))  # on the device until drain_metrics
        if c.loop == "sequential":
            self.acting = self.learner.params  # on the learner's device already
        return calls * k

    def drain_metrics(self) -> tuple[list[list[float]], bool]:
        """The metrics of the update calls since the last drain, as host rows of floats (one per update),
        and whether they are all finite (a NaN or infinite loss stops the run)."""
        rows = metric_rows(self._pending)
        self._pending = []
        return rows, all_finite(rows)

    def average_params(self):
        """The online params' moving average (``--average-updates``), or None when none is kept."""
        return self.learner.average_params

    # -- checkpoints ------------------------------------------------------------------------------

    def acting_params(self):
        """The params the actors act on, for a checkpoint: one update call behind in the overlapped
        loop (None in the sequential one, where they are the learner's)."""
        return self.acting if self.config.loop == "overlapped" else None

    def restore(self, learner, acting) -> None:
        """The learner state and acting params a checkpoint held (acting None: the learner's params)."""
        self.learner = learner
        self.acting = jax.device_put(learner.params if acting is None else acting, self.act_device)
