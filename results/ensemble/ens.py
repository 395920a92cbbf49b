"""Snapshot-ensemble probe: average the Q-values of several params of one run, play eps-greedy."""
import json, sys, time
from pathlib import Path
import jax, jax.numpy as jnp, numpy as np
from jax_mario.checkpoint import load_params
from jax_mario.networks import head_of, q_network
from jax_mario.model import read_model_config
from jax_mario import rundir
from jax_mario.components import make_environment

episodes, seed, eps = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
paths = [Path(p) for p in sys.argv[4:]]
config = read_model_config(Path("/root/runs/flag-eval/models/flag-seed0-clear-500k.msgpack"))
env = make_environment(config, render_mode=None, sticky=0.0)
n = int(env.action_space.n)
ps = [load_params(p, n, True) for p in paths]
stack = jax.tree.map(lambda *xs: jnp.stack(xs), *ps)
net = q_network(n, True)
@jax.jit
def act(stack, obs, epsilon, key):
    q = jax.vmap(net.apply, (0, None))(stack, obs).mean(0)
    ek, ak = jax.random.split(key)
    ra = jax.random.randint(ak, q.shape[:1], 0, q.shape[-1])
    return jnp.where(jax.random.uniform(ek, q.shape[:1]) < epsilon, ra, jnp.argmax(q, -1))
key = jax.random.key(seed); t = 0; wins = []; xs = []
t0 = time.time()
for e in range(episodes):
    obs, info = env.reset(seed=seed + e); done = False; mx = 0
    while not done:
        a = int(act(stack, obs[None], eps, jax.random.fold_in(key, t))[0])
        obs, r, term, trunc, info = env.step(a); t += 1; mx = max(mx, int(info["x_pos"])); done = term or trunc
    wins.append(bool(info["flag_get"])); xs.append(mx)
    print(f"{e+1} {'flag' if wins[-1] else 'no'} {mx} wins {sum(wins)}/{e+1} {time.time()-t0:.0f}s", flush=True)
print(json.dumps({"paths": [str(p) for p in paths], "episodes": episodes, "seed": seed, "epsilon": eps,
                  "win_rate": float(np.mean(wins)), "mean_max_x": float(np.mean(xs)), "max_x": xs}))
