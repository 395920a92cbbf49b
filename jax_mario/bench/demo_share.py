"""`bench.py demo-share RUN_DIR`: the share of every batch DQfD's priority bonus would give a run's
demonstration, against the fixed share it trained with (issue 23).

DQfD (Hester et al. 2018, section 3.1) keeps the demonstration in one prioritized replay with the
agent's own transitions, p_i = |delta_i| + eps, with a larger eps for demonstration transitions
(eps_d = 1.0 against eps_a = 0.001): a bonus, not a quota. This project draws a fixed share of
every batch from the demonstration instead (``--demo-share``, jax_mario.replay.demonstration). Which one
a run needs is measured here, at a run's checkpoint: the agent's priorities are its sum tree's
leaves (p_a^alpha, as prioritized replay left them), the demonstration's are its |delta| under the
checkpoint's params plus the bonus, and DQfD's rule would draw the demonstration with probability

    sum_d (|delta_d| + eps_d)^alpha / (sum_d (|delta_d| + eps_d)^alpha + sum_a p_a^alpha).
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from jax_mario.learner.updates import update
from jax_mario.storage import checkpoint, rundir
from jax_mario.training.build import (
    demo_cache,
    make_demo,
    make_environment,
    make_replay,
)

DQFD_DEMO_BONUS = 1.0  # eps_d of Hester et al. (2018), whose agent transitions get eps_a = 0.001


def bonus_share(agent_leaves, demo_abs_td, alpha: float, bonus: float = DQFD_DEMO_BONUS) -> float:
    """The probability that DQfD's proportional prioritization draws a demonstration transition,
    given the agent's leaves (already p^alpha) and the demonstration's |TD errors|."""
    demo = (np.asarray(demo_abs_td, np.float64) + bonus) ** alpha
    return float(demo.sum() / (demo.sum() + np.sum(agent_leaves, dtype=np.float64)))


def measure(run_dir: Path, bonus: float = DQFD_DEMO_BONUS) -> dict:
    """At ``run_dir``'s newest checkpoint: the fixed share it trained with, the share DQfD's bonus
    would give its demonstration, and the |TD errors| behind them. ValueError for a run without a
    demonstration or without prioritized replay (there is no agent priority to compare with)."""
    from jax_mario.training.agent import make_learner

    config = rundir.read_config(run_dir)
    if config.demo == "none" or config.priority == "none":
        raise ValueError(f"{run_dir}: trained with --demo {config.demo} and --priority {config.priority}; "
                         "the measurement needs a demonstration and prioritized replay")
    probe = make_environment(config)
    num_actions, obs_shape = int(probe.action_space.n), probe.observation_space.shape
    probe.close()
    demo = make_demo(config, demo_cache(run_dir), progress=lambda message: None)
    replay = make_replay(config, obs_shape, demo)
    loaded = checkpoint.load_checkpoint(run_dir, make_learner(config, jax.random.key(0), num_actions), replay)
    agent, store = replay.agent, replay.store
    leaves = agent.tree.leaves()[:len(agent)]
    shown = store.gather(np.arange(len(store)))._replace(demo=np.ones(len(store), np.float32))
    _, metrics = update(loaded["learner"], shown)  # the TD errors before the step, as a draw would see them
    demo_td = np.asarray(metrics["abs_td"], np.float64)
    agent_p = np.asarray(leaves, np.float64) ** (1 / agent.alpha)  # back to |delta| + eps
    share = bonus_share(leaves, demo_td, agent.alpha, bonus)
    return {
        "run_dir": str(run_dir), "agent_steps": int(loaded["step"]), "alpha": agent.alpha, "bonus": bonus,
        "agent_transitions": len(agent), "demo_transitions": len(store),
        "agent_priority_median": float(np.median(agent_p)), "agent_priority_mean": float(agent_p.mean()),
        "demo_abs_td_median": float(np.median(demo_td)), "demo_abs_td_mean": float(demo_td.mean()),
        "fixed_share": config.demo_share, "bonus_share": share,
        # A benchmark's ratio against its reference: how much of the fixed share the bonus would give.
        "ratio": share / config.demo_share if config.demo_share else None,
    }


def print_demo_share(res: dict) -> None:
    """The measurement in two lines."""
    print(f"{res['run_dir']} at {res['agent_steps']:,} agent steps: {res['agent_transitions']:,} agent transitions "
          f"(|delta| + eps: median {res['agent_priority_median']:.3f}, mean {res['agent_priority_mean']:.3f}), "
          f"{res['demo_transitions']} of the demonstration (|delta| median {res['demo_abs_td_median']:.3f}, "
          f"mean {res['demo_abs_td_mean']:.3f}); alpha {res['alpha']}")
    print(f"DQfD's bonus (eps_d {res['bonus']}) would draw the demonstration for {100 * res['bonus_share']:.2f} % "
          f"of every batch; the run drew a fixed {100 * res['fixed_share']:.0f} %"
          + (f" (ratio {res['ratio']:.3f})" if res["ratio"] is not None else ""))
