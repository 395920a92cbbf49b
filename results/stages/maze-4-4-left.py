"""From 4-4's middle floor right of the one-block hole (x ~1,600), does walking left drop Mario into the lowest corridor?"""
import json
from jax_mario.envs.actions import ACTION_SETS
from jax_mario.envs.mario import make_env
d = json.load(open('results/stages/demo-4-4-maze-18a7ad5.json'))
paper, cx = ACTION_SETS["paper"], ACTION_SETS["complex"]
idx = {frozenset(b): i for i, b in enumerate(cx)}
to_cx = [idx[frozenset(b)] for b in paper]
print(paper)
env = make_env(4, 4, actions="complex")
env.reset()
for a in d["actions"][:348]:
    _, _, _, _, info = env.step(to_cx[int(a)])
print("at", info["x_pos"], info["loop"])
left = idx[frozenset(["left"])]
for t in range(40):
    _, _, te, tr, info = env.step(left)
    print(t, info["x_pos"], info["loop"][1], info["loop"][2], te)
    if info["loop"][1] == 176 and info["loop"][2] == 0: print("IN THE LOWEST CORRIDOR"); break
