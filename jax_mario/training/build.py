"""The pieces a :class:`jax_mario.config.Config` names, built for the Trainer, evaluation and the
benchmarks alike: its environment, its demonstration, its replay buffer and its episode starts
(host-side: no JAX here)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from jax_mario.config import Config
from jax_mario.demo.cache import Demo, DemoError, cached_demo, demo_summary
from jax_mario.envs.actions import ACTION_SETS
from jax_mario.envs.corridor import ACTIONS as CORRIDOR_ACTIONS
from jax_mario.envs.corridor import Corridor
from jax_mario.envs.mario import make_env
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.replay.demonstration import DemoReplay, fill_store
from jax_mario.replay.frames import FrameReplayBuffer
from jax_mario.replay.prioritized import PrioritizedReplay
from jax_mario.starts.level_start import LevelStart
from jax_mario.training.demo_anneal import AnnealedDemonstration, FixedDemonstration


def make_environment(config: Config, render_mode: str | None = None, sticky: float = 0.0):
    """The environment a config names: Mario as the paper plays it (with ``sticky`` actions for an
    evaluation under Machado et al.'s protocol), or the CI corridor (deterministic always)."""
    if config.env == "corridor":
        return Corridor(frame_stack=config.frame_stack, render_mode=render_mode)
    return make_env(config.world, config.stage, config.actions, config.reward, config.frame_skip,
                    config.frame_stack, config.stall_steps, render_mode, sticky)


def num_actions(config: Config) -> int:
    """The size of the action set the config's environment plays, without starting an emulator."""
    return len(CORRIDOR_ACTIONS) if config.env == "corridor" else len(ACTION_SETS[config.actions])


def demo_cache(run_dir: Path) -> Path:
    """Where a run's searched demonstrations are kept: beside its directory, so every seed of a
    benchmark shares one search."""
    return Path(run_dir).parent / ".demo-cache"


def make_demo(config: Config, cache_dir: Path, progress=print) -> Demo | None:
    """The demonstration a config names, with a line to ``progress`` on what it is: none; on Mario
    the search's path (jax_mario.demo.search, made once per world, stage, action set, frame skip and reward
    in ``cache_dir``); on the corridor its one shortest path. ValueError if the search found no way
    to the flag, DemoError."""
    if config.demo == "none":
        return None
    if config.env == "corridor":
        path = Corridor(frame_stack=config.frame_stack).solution()
        progress(f"demonstration: the corridor's shortest path, {len(path)} steps")
        return Demo(0, 0, "corridor", 1, "corridor", path, list(range(2, len(path) + 2)), [0.0] * (len(path) - 1)
                    + [1.0], True, 0.0)
    demo, cached = cached_demo(cache_dir, config.world, config.stage, config.actions, config.reward,
                               config.frame_skip, progress)
    if not demo.flag:
        raise DemoError(f"--demo search: the search of {config.world}-{config.stage} {demo_summary(demo)}")
    how = f"from the cache in {cache_dir}" if cached else f"found by search in {demo.search_seconds:.0f} s"
    progress(f"demonstration: {len(demo)} agent steps to the flag, {how}")
    if config.demo_repairs:
        from jax_mario.demo.repairs import cached_repairs

        # Like the demonstration, the expert's data and not the run's: one search for every seed.
        repairs, cached = cached_repairs(cache_dir, demo, config.demo_repairs, progress=progress)
        found = sum(r.flag for r in repairs)
        how = "from the cache" if cached else f"searched in {sum(r.search_seconds for r in repairs):.0f} s"
        progress(f"repairs: {found} of {len(repairs)} reach the flag after their wrong action, {how}")
        demo = dataclasses.replace(demo, repairs=tuple(repairs))
    return demo


def make_replay(config: Config, obs_shape: tuple[int, ...], demo: Demo | None = None):
    """The replay buffer a config names; ``auto`` stores frames once above 100,000 transitions. With a
    demonstration, its store beside it (jax_mario.replay.demonstration), filled through the config's environment."""
    kind = config.replay
    if kind == "auto":
        kind = "frames" if config.buffer_size > 100_000 else "stacks"
    cls = FrameReplayBuffer if kind == "frames" else ReplayBuffer
    buffer = cls(config.buffer_size, obs_shape, config.seed, config.n_step, config.gamma)
    if config.priority != "none":
        buffer = PrioritizedReplay(buffer, config.priority_alpha, config.priority_beta, config.beta_steps,
                                   config.priority_eps)
    if demo is None:
        return buffer
    env = make_environment(config)
    try:
        store = fill_store(env, demo.actions, config.seed + 1, config.n_step, config.gamma, demo.repairs)
    except ValueError as e:  # the run's pipeline (its stall truncation, say) does not replay it to the flag
        raise DemoError(f"--demo: {e}") from None
    finally:
        env.close()
    return DemoReplay(buffer, store, config.demo_share)


def make_starts(config: Config, demo: Demo | None = None, num_actions: int = 5):
    """Where a config's episodes start: the level start (the paper), the frontier archive of save
    states (Go-Explore, jax_mario.starts.frontier) or the backward curriculum over the demonstration
    (Salimans & Chen 2018, jax_mario.starts.backward)."""
    if config.restarts == "backward":
        from jax_mario.starts.backward import BackwardRestarts

        return BackwardRestarts(demo.actions, config.num_envs, config.restart_prob, config.seed, config.backward_first,
                                config.backward_stride, config.backward_rate, config.backward_window,
                                config.backward_spread, config.backward_noise, num_actions)
    if config.restarts == "frontier":
        from jax_mario.starts.frontier import FrontierRestarts

        return FrontierRestarts(config.num_envs, config.restart_prob, config.restart_cell, config.restart_every,
                                config.seed, config.restart_weights, config.restart_reach,
                                config.restart_refresh)
    return LevelStart()


def make_demo_schedule(config: Config):
    """How the demonstration's share and margin weight move: fixed (DQfD), or annealed from the first
    greedy clear (``--demo-anneal``, jax_mario.training.demo_anneal)."""
    if config.demo_anneal:
        return AnnealedDemonstration(config.demo_share, config.demo_anneal)
    return FixedDemonstration()
