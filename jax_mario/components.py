"""The pieces a :class:`jax_mario.config.Config` names, built for the Trainer, evaluation and the
benchmarks alike: its environment and its replay buffer (host-side: no JAX here)."""

from __future__ import annotations

from jax_mario.config import Config
from jax_mario.corridor import Corridor
from jax_mario.env import make_env
from jax_mario.frame_replay import FrameReplayBuffer
from jax_mario.priority import PrioritizedReplay
from jax_mario.replay import ReplayBuffer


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
    buffer = cls(config.buffer_size, obs_shape, config.seed, config.n_step, config.gamma)
    if config.priority == "none":
        return buffer
    return PrioritizedReplay(buffer, config.priority_alpha, config.priority_beta, config.beta_steps,
                             config.priority_eps)
