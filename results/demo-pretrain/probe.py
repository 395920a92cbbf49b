"""How many DQfD pre-training updates make greedy follow the demonstration? (probe, not timed)"""
import sys, json
import jax, jax.numpy as jnp, numpy as np
from pathlib import Path
from jax_mario.config import Config
from jax_mario.presets import apply_preset
from jax_mario.components import make_environment, make_replay
from jax_mario.demo import cached_demo
from jax_mario.learner import create_state, pretrain

config = Config(**apply_preset("demo", {}))
demo, _ = cached_demo(Path.home() / "runs/demo-cache")
env = make_environment(config)
obs0, _ = env.reset()
states = [obs0]
for a in demo.actions[:-1]:
    states.append(env.step(a)[0])
states = np.stack(states)
replay = make_replay(config, env.observation_space.shape, demo)
state = create_state(jax.random.key(config.seed), 5, config.variant, config.lr, config.gamma, config.target_every,
                     config.huber_delta, dueling=True, margin=config.demo_margin, margin_weight=config.demo_margin_weight)
q = jax.jit(state.apply_fn)
acts = np.array(demo.actions)
done = 0
for n in [250, 500, 1000, 2000, 3000, 4000]:
    state, loss = pretrain(state, replay.sample_store, 32, n - done)
    done = n
    qs = np.asarray(q(state.params, states))
    acc = float((qs.argmax(1) == acts).mean())
    first_wrong = int(np.argmax(qs.argmax(1) != acts)) if acc < 1 else len(acts)
    # greedy from the start
    obs, info = env.reset(); maxx = 0; flag = False
    for t in range(2000):
        a = int(np.asarray(q(state.params, obs[None]))[0].argmax())
        obs, r, term, trunc, info = env.step(a)
        maxx = max(maxx, info["x_pos"])
        if term or trunc:
            flag = bool(info["flag_get"]); break
    print(json.dumps({"updates": n, "loss": round(loss, 4), "accuracy": round(acc, 3), "first_wrong": first_wrong,
                      "greedy_max_x": int(maxx), "greedy_flag": flag, "greedy_steps": t + 1}), flush=True)
