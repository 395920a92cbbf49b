"""bench.py env: the emulator pipeline's frames/s against the raw emulator's, on the same frames.

The pipeline (frame skip, max-pool, grayscale, resize, stack, the paper's reward: jax_mario.envs.mario)
plays a seeded random action sequence; the bare emulator then replays exactly the frames it
emulated, and the stock Gymnasium wrapper stack people build for Mario plays the same actions, as
a second reference (see jax_mario.cli.bench for how the rounds are run and the best one kept).
"""

from __future__ import annotations

import time

import numpy as np

from jax_mario.envs.mario import make_env


def _record_pipeline(env, actions: np.ndarray) -> tuple[float, list[tuple[int, int, bool]]]:
    """Run the full pipeline; return seconds and, per agent step, (byte, frames, reset after)."""
    env.reset(seed=0)
    trace = []
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, info = env.step(int(a))
        done = terminated or truncated
        if done:
            env.reset()
        trace.append((env.controller_bytes[a], info["frames"], done))
    return time.perf_counter() - start, trace


def _replay_raw(nes, trace) -> float:
    """Replay the pipeline's exact frames on a bare emulator: frame advances and resets only."""
    nes.reset(seed=0)
    start = time.perf_counter()
    for byte, frames, done in trace:
        for _ in range(frames):
            nes._frame_advance(byte)
        if done:
            nes.reset()
    return time.perf_counter() - start


def _stock_stack(world: int, stage: int, frame_skip: int):
    """The usual Gymnasium wrapper stack people build for Mario, for comparison."""
    import gym_super_mario_bros
    from gymnasium.wrappers import (
        FrameStackObservation,
        GrayscaleObservation,
        MaxAndSkipObservation,
        ResizeObservation,
    )
    from nes_py.wrappers import JoypadSpace

    from jax_mario.envs.actions import ACTION_SETS

    env = gym_super_mario_bros.make(f"SuperMarioBros-{world}-{stage}-v0")
    env = JoypadSpace(env, [list(b) for b in ACTION_SETS["paper"]])
    env = MaxAndSkipObservation(env, skip=frame_skip)
    env = GrayscaleObservation(env)
    env = ResizeObservation(env, (84, 84))
    return FrameStackObservation(env, 4)


def _run_stock(env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - start


def bench_env(
    steps: int = 1500, rounds: int = 3, seed: int = 0, world: int = 1, stage: int = 1,
    frame_skip: int = 4, stock: bool = True, progress=print,
) -> dict:
    """Frames/s of the raw emulator and of the full pipeline on the same random actions.

    The pipeline (skip, max-pool, grayscale, resize, stack, the paper's reward) runs a
    seeded random action sequence; the raw emulator then replays exactly the frames it
    emulated (the emulator is deterministic) with nothing but frame advances and resets.
    ``ratio`` = pipeline / raw. With ``stock`` the stock Gymnasium wrapper stack runs
    the same actions for a second reference.
    """
    env = make_env(world, stage, frame_skip=frame_skip)
    actions = np.random.default_rng(seed).integers(env.action_space.n, size=steps)
    from gym_super_mario_bros import SuperMarioBrosEnv

    raw = SuperMarioBrosEnv(target=(world, stage))
    best_pipe = best_raw = np.inf
    for r in range(rounds):
        secs, trace = _record_pipeline(env, actions)
        best_pipe = min(best_pipe, secs)
        best_raw = min(best_raw, _replay_raw(raw, trace))
        progress(f"  round {r + 1}/{rounds}: pipeline {secs:.2f} s, raw best {best_raw:.2f} s")
    frames = sum(f for _, f, _ in trace)
    result = {
        "benchmark": "env",
        "world": world, "stage": stage, "frame_skip": frame_skip,
        "agent_steps": steps, "frames": frames, "rounds": rounds,
        "raw_fps": frames / best_raw,
        "pipeline_fps": frames / best_pipe,
        "pipeline_agent_steps_per_s": steps / best_pipe,
    }
    result["ratio"] = result["pipeline_fps"] / result["raw_fps"]
    if stock:
        stock_env = _stock_stack(world, stage, frame_skip)
        best_stock = min(_run_stock(stock_env, actions) for _ in range(max(1, rounds - 1)))
        # The stock stack does not stop a skip at the terminal frame: count its frames as steps x skip.
        result["stock_fps"] = steps * frame_skip / best_stock
        result["pipeline_over_stock"] = result["pipeline_fps"] / result["stock_fps"]
        stock_env.close()
    env.close()
    raw.close()
    return result


def print_env(res: dict) -> None:
    print(f"env benchmark: {res['world']}-{res['stage']}, frame skip {res['frame_skip']}, "
          f"{res['agent_steps']} random agent steps ({res['frames']} frames), best of {res['rounds']} rounds")
    print(f"  raw emulator, frame advance only   {res['raw_fps']:8.0f} frames/s   (reference)")
    print(f"  jax_mario pipeline                 {res['pipeline_fps']:8.0f} frames/s   "
          f"ratio {res['ratio']:.3f}   ({res['pipeline_agent_steps_per_s']:.0f} agent steps/s)")
    if "stock_fps" in res:
        print(f"  stock Gymnasium wrapper stack      {res['stock_fps']:8.0f} frames/s   "
              f"pipeline / stock {res['pipeline_over_stock']:.2f}x")
