"""The learning benchmark: train on 1-1, then the trained policy against random, in one run.

``python bin/bench.py learn`` (see jax_mario.bench for the CLI). The settings it changes
from the paper's are listed in :data:`LEARN_SETTINGS`; each is a train.py flag.
"""

from __future__ import annotations

import time
from pathlib import Path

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
    "loop": "sequential",          # the order runs A and B in the README were measured with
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


def print_learn(res: dict) -> None:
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
