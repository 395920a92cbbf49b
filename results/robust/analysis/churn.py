"""Policy churn (Schaul et al. 2022): how many greedy actions change between a lineage's consecutive snapshots.

A fixed set of states: the reference agent's greedy episode from the level start, and `episodes` episodes of it at
epsilon 0.05 (training's epsilon; draw seed 0), every state of each. For each lineage (a label and its snapshots,
in agent-step order) the share of those states whose greedy action differs between snapshot k and k-1, and between
snapshot k and the reference. A scratch analysis, kept for the record (docs/results.md cites its output).
Usage: churn.py REFERENCE EPISODES LABEL=SNAP1,SNAP2,... [LABEL=...]   (stdout: one JSON object)
"""
import json
import sys
from pathlib import Path

import numpy as np

from jax_mario.cli.common import params_source
from jax_mario.storage.shipped import load_policy
from jax_mario.training.build import num_actions
from jax_mario.training.evaluation import Players

ref_src, episodes = Path(sys.argv[1]), int(sys.argv[2])
config, ref_path, dueling = params_source(ref_src, None)
n = num_actions(config)
ref = load_policy(ref_path, n, dueling)
players = Players(config, 1)
env, q = players.envs[0], players.q_fn
rng = np.random.default_rng(0)
obs_all = []
for e in range(episodes + 1):
    epsilon = 0.0 if e == 0 else 0.05
    obs, _ = env.reset()
    while True:
        obs_all.append(obs)
        a = int(rng.integers(n)) if rng.random() < epsilon else int(np.asarray(q(ref, obs[None])).argmax(-1)[0])
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
states = np.stack(obs_all)


def greedy(params) -> np.ndarray:
    return np.concatenate([np.asarray(q(params, states[i:i + 256])).argmax(-1) for i in range(0, len(states), 256)])


g_ref = greedy(ref)
out = {"reference": str(ref_path), "states": len(states), "episodes_at_0.05": episodes, "lineages": {}}
for spec in sys.argv[3:]:
    label, paths = spec.split("=", 1)
    acts = [greedy(load_policy(Path(p), n, dueling)) for p in paths.split(",")]
    step = [float(np.mean(a != b)) for a, b in zip(acts[1:], acts[:-1])]
    vs_ref = [float(np.mean(a != g_ref)) for a in acts]
    out["lineages"][label] = {"snapshots": paths.split(","), "changed_from_previous": step,
                              "mean_changed_from_previous": float(np.mean(step)) if step else None,
                              "changed_from_reference": vs_ref}
players.close()
print(json.dumps(out))
