"""Benchmarks: figures and ratios against a reference measured in the same run.

The machines this runs on are noisy, so every figure comes with a reference taken
in the same process, rounds alternate between the contenders, and the best round
of each is kept (as ``timeit`` does): the ratio is what to read, not the absolute.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from pathlib import Path

import numpy as np

from jax_mario.cli import Parser
from jax_mario.config import add_config_flags
from jax_mario.env import make_env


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

    from jax_mario.env import ACTION_SETS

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


# What bench.py learn changes from the paper's defaults to learn 1-1 within a CPU budget; every
# one is a train.py flag, recorded in the run's config.json, and may be overridden on the command line.
LEARN_SETTINGS = {
    "n_step": 3,                   # 3-step returns carry the x-progress reward back faster
    "train_every": 4,              # one update per 4 agent steps, as Mnih et al. (the paper: 1)
    "epsilon_schedule": "linear",  # explore over the first 40 % of the budget instead of ~400 updates
    "epsilon_end": 0.05,
    "target_every": 500,           # updates, = 2,000 agent steps at train_every 4
    "learning_starts": 2000,
    "stall_steps": 100,            # end episodes stuck in front of a pipe after 100 steps
}


def bench_learn(overrides: dict, total_steps: int, eval_episodes: int, eval_epsilon: float,
                record: str | None = None, progress=print) -> dict:
    """Train on 1-1 for ``total_steps`` agent steps, then evaluate the trained params and the
    random policy over the same number of episodes, in one process."""
    from jax_mario.checkpoint import load_params
    from jax_mario.config import Config
    from jax_mario.evaluate import Recorder, evaluate
    from jax_mario.rundir import default_run_dir
    from jax_mario.train import Trainer, make_environment

    settings = {**LEARN_SETTINGS, "epsilon_steps": int(0.4 * total_steps), **overrides,
                "total_steps": total_steps, "episodes": 10**9}
    config = Config(**settings)
    run_dir = Path(config.run_dir) if config.run_dir else default_run_dir(config, root="runs/bench-learn")
    config = config.replace(run_dir=str(run_dir))
    progress(f"training {config.variant} for {total_steps} agent steps into {run_dir}")
    start = time.perf_counter()
    if Trainer(config, run_dir).run() != 0:
        raise RuntimeError(f"training stopped early: see {run_dir}")
    train_seconds = time.perf_counter() - start
    env = make_environment(config,
                           render_mode="rgb_array" if record else None)
    recorder = Recorder(record) if record else None
    params = load_params(run_dir / "params.msgpack", int(env.action_space.n))
    trained = evaluate(env, params, eval_episodes, eval_epsilon, config.seed, recorder, progress=progress)
    if recorder is not None:
        recorder.close()
    random = evaluate(make_environment(config), None, eval_episodes, seed=config.seed, progress=progress)
    return {
        "benchmark": "learn", "variant": config.variant, "total_steps": total_steps, "run_dir": str(run_dir),
        "train_seconds": train_seconds, "agent_steps_per_s": total_steps / train_seconds,
        "eval_episodes": eval_episodes, "eval_epsilon": eval_epsilon,
        "trained": {k: trained[k] for k in ("mean_max_x_pos", "max_max_x_pos", "win_rate", "mean_reward")},
        "random": {k: random[k] for k in ("mean_max_x_pos", "max_max_x_pos", "win_rate", "mean_reward")},
        "trained_max_x": [r["max_x_pos"] for r in trained["per_episode"]],
        "random_max_x": [r["max_x_pos"] for r in random["per_episode"]],
        "ratio": trained["mean_max_x_pos"] / random["mean_max_x_pos"],
        "settings": config.to_dict(),
    }


def _print_learn(res: dict) -> None:
    t, r = res["trained"], res["random"]
    print(f"learn benchmark: {res['variant']} on 1-1, {res['total_steps']} agent steps in "
          f"{res['train_seconds'] / 60:.1f} min ({res['agent_steps_per_s']:.0f} agent steps/s), "
          f"{res['eval_episodes']} evaluation episodes each")
    print(f"  {'policy':<28} {'mean max x_pos':>15} {'best':>6} {'flag rate':>10} {'mean reward':>12}")
    print(f"  {'trained, epsilon ' + str(res['eval_epsilon']):<28} {t['mean_max_x_pos']:>15.0f} "
          f"{t['max_max_x_pos']:>6} {100 * t['win_rate']:>9.0f}% {t['mean_reward']:>12.1f}")
    print(f"  {'random (reference)':<28} {r['mean_max_x_pos']:>15.0f} {r['max_max_x_pos']:>6} "
          f"{100 * r['win_rate']:>9.0f}% {r['mean_reward']:>12.1f}")
    print(f"  ratio trained / random, mean max x_pos: {res['ratio']:.2f}   (run: {res['run_dir']})")


def _print_env(res: dict) -> None:
    print(f"env benchmark: {res['world']}-{res['stage']}, frame skip {res['frame_skip']}, "
          f"{res['agent_steps']} random agent steps ({res['frames']} frames), best of {res['rounds']} rounds")
    print(f"  raw emulator, frame advance only   {res['raw_fps']:8.0f} frames/s   (reference)")
    print(f"  jax_mario pipeline                 {res['pipeline_fps']:8.0f} frames/s   "
          f"ratio {res['ratio']:.3f}   ({res['pipeline_agent_steps_per_s']:.0f} agent steps/s)")
    if "stock_fps" in res:
        print(f"  stock Gymnasium wrapper stack      {res['stock_fps']:8.0f} frames/s   "
              f"pipeline / stock {res['pipeline_over_stock']:.2f}x")


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="bench.py", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="which", required=True, metavar="{env,learn}")
    p_env = sub.add_parser("env", help="emulator pipeline frames/s against the raw emulator")
    p_env.add_argument("--steps", type=int, default=1500, help="agent steps per round (default 1500)")
    p_env.add_argument("--rounds", type=int, default=3, help="alternating rounds (default 3)")
    p_env.add_argument("--seed", type=int, default=0)
    p_env.add_argument("--no-stock", action="store_true", help="skip the stock Gymnasium stack")
    p_env.add_argument("--json", action="store_true", help="print one JSON object")
    p_learn = sub.add_parser("learn", help="train on 1-1, then the trained policy against random")
    p_learn.add_argument("--eval-episodes", type=int, default=10, help="episodes for each policy (default 10)")
    p_learn.add_argument("--eval-epsilon", type=float, default=0.02,
                         help="exploration of the trained policy (default 0.02, the paper's)")
    p_learn.add_argument("--record", metavar="FILE", help="record the trained policy's episodes (.gif/.mp4)")
    p_learn.add_argument("--json", action="store_true", help="print one JSON object")
    add_config_flags(p_learn)
    args = vars(parser.parse_args(argv))
    which, as_json = args.pop("which"), args.pop("json")
    log = (lambda msg: print(msg, file=sys.stderr)) if as_json else print
    if which == "env":
        if args["steps"] < 1 or args["rounds"] < 1:
            parser.error("--steps and --rounds must be >= 1")
        res = bench_env(args["steps"], args["rounds"], args["seed"], stock=not args["no_stock"], progress=log)
    else:
        total = args.pop("total_steps", 150_000)
        episodes, epsilon, record = args.pop("eval_episodes"), args.pop("eval_epsilon"), args.pop("record")
        try:
            res = bench_learn(args, total, episodes, epsilon, record, progress=log)
        except ValueError as e:
            parser.error(str(e))
    if as_json:
        print(json.dumps(res))
    else:
        (_print_env if which == "env" else _print_learn)(res)
    return 0
