"""Does the greedy policy read the status bar (score, coins, clock)? Along its greedy episode, swap the
top HUD rows of every frame of the stack for those of the observation `lag` steps away, and count how
often the greedy action changes; a control swaps the same rows at the same lag only where they are equal."""
import sys, json
from pathlib import Path
import numpy as np
from jax_mario.cli.common import params_source
from jax_mario.playback.perturbation import greedy_path
from jax_mario.storage.shipped import load_policy
from jax_mario.training.build import num_actions
from jax_mario.training.evaluation import Players

src = Path(sys.argv[1]); rows = int(sys.argv[2]); lags = [int(x) for x in sys.argv[3].split(',')]
config, params_path, dueling = params_source(src, None)
params = load_policy(params_path, num_actions(config), dueling)
players = Players(config, 1)
env, q = players.envs[0], players.q_fn
starts, _, row = greedy_path(env, q, params)  # the greedy episode's save state before each step
O = np.stack([env.restore(start.snapshot)[0] for start in starts])
greedy = np.asarray(q(params, O)).argmax(-1)
out = {"source": str(src), "rows": rows, "steps": len(O), "flag": row["flag_get"], "max_x": row["max_x_pos"]}
for lag in lags:
    n = len(O) - lag
    A = O[:n].copy(); A[:, :, :rows, :] = O[lag:lag + n, :, :rows, :]
    changed_hud = np.any(O[:n, :, :rows, :] != O[lag:lag + n, :, :rows, :], axis=(1, 2, 3))
    flips = np.asarray(q(params, A)).argmax(-1) != greedy[:n]
    # the rest of the picture from `lag` away, the HUD kept: how much do the non-HUD rows matter (reference)
    B = O[:n].copy(); B[:, :, rows:, :] = O[lag:lag + n, :, rows:, :]
    flips_b = np.asarray(q(params, B)).argmax(-1) != greedy[:n]
    out[f"lag{lag}"] = {"hud_differs": int(changed_hud.sum()), "flips_where_hud_differs": int(flips[changed_hud].sum()),
                        "flips_where_hud_same": int(flips[~changed_hud].sum()), "n": int(n),
                        "rest_swapped_flips": int(flips_b.sum())}
print(json.dumps(out))
players.close()
