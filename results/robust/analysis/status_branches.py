"""Branches off the greedy path (one wrong action at step k), played greedily to the end: Mario's status
(small/tall) at the end and the outcome, against the greedy path's own status."""
import sys, json, collections
from pathlib import Path
import numpy as np
from jax_mario.cli.common import params_source
from jax_mario.playback.perturbation import greedy_path
from jax_mario.storage.shipped import load_policy
from jax_mario.training.build import num_actions
from jax_mario.training.evaluation import Players

src = Path(sys.argv[1]); every = int(sys.argv[2]); upto = int(sys.argv[3])
config, pp, dueling = params_source(src, None)
params = load_policy(pp, num_actions(config), dueling)
players = Players(config, 1); env, q = players.envs[0], players.q_fn
act = lambda o: int(np.asarray(q(params, o[None])).argmax())
def run(obs, info):
    statuses = [info['status']]
    while True:
        obs, r, te, tr, info = env.step(act(obs)); statuses.append(info['status'])
        if te or tr: return info, statuses
starts, path, row = greedy_path(env, q, params)  # the greedy episode's save state before each step
gs = [env.restore(start.snapshot)[1]['status'] for start in starts]
print('greedy', row['flag_get'], row['max_x_pos'], 'status changes', [(i, s) for i, s in enumerate(gs) if i == 0 or gs[i-1] != s])
rows = []
for k in range(0, min(upto, len(path)), every):
    for a in range(players.num_actions):
        if a == path[k]: continue
        env.restore(starts[k].snapshot)
        o2, r, te, tr, i2 = env.step(a)
        if te or tr: rows.append((k, a, bool(i2['flag_get']), i2['x_pos'], i2['status'], i2['status'])); continue
        end, st = run(o2, i2)
        rows.append((k, a, bool(end["flag_get"]), int(end["x_pos"]), collections.Counter(st).most_common(1)[0][0], st[-1])); print(rows[-1], flush=True)
tab = collections.Counter((r[2], r[4]) for r in rows)
print(json.dumps({"branches": len(rows), "by_(flag, main status)": {f"{k}": v for k, v in tab.items()}}))
for r in rows:
    if not r[2]: print('lost', r)
players.close()
