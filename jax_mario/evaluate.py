"""Play saved params (or the random policy) and record the episodes (paper section 4).

The paper showed three recordings: a random agent, its DQN and its DDQN. Here
:func:`evaluate` plays any of them for N episodes and reports the win rate, the
mean and max of each episode's furthest x_pos and the mean reward;
:class:`Recorder` writes every emulator frame at full resolution as GIF or MP4.

The emulator is deterministic, so at epsilon 0 every episode of a greedy policy is
the same episode; the paper's agents always kept epsilon 0.02.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import jax
import numpy as np

from jax_mario.exploration import make_policy
from jax_mario.networks import head_of, q_network

RECORD_FORMATS = (".gif", ".mp4")
NES_FPS = 60
GIF_EVERY = 3  # GIF delays come in 10 ms units and browsers floor them at 20 ms: play 20 of 60 frames/s


class Recorder:
    """Streams full-resolution frames to a GIF (every third frame, real time) or an MP4 (60 fps)."""

    def __init__(self, path: Path):
        import imageio.v2 as imageio

        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in RECORD_FORMATS:
            raise ValueError(f"cannot record to {self.path}: valid formats are {', '.join(RECORD_FORMATS)}")
        if suffix == ".gif":
            self._writer = imageio.get_writer(self.path, mode="I", duration=1000 * GIF_EVERY / NES_FPS, loop=0)
            self._every = GIF_EVERY
        else:
            self._writer = imageio.get_writer(self.path, fps=NES_FPS, codec="libx264", quality=7,
                                              macro_block_size=16)
            self._every = 1
        self._count = 0

    def add(self, frames) -> None:
        for frame in frames:
            if self._count == 0:
                with warnings.catch_warnings():
                    # The first MP4 frame starts ffmpeg by fork and exec: safe, though Python warns
                    # about forking a multithreaded (JAX) process.
                    warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
                    self._writer.append_data(frame)
            elif self._count % self._every == 0:
                self._writer.append_data(frame)
            self._count += 1

    def close(self) -> None:
        self._writer.close()


def evaluate(env, params=None, episodes: int = 10, epsilon: float = 0.0, seed: int = 0,
             recorder: Recorder | None = None, progress=None, trace: list | None = None) -> dict:
    """Play ``episodes`` episodes: epsilon-greedy on ``params``, or uniformly random if None.

    Returns the summary and, per episode, reward, max x_pos, flag and length. With a
    ``trace`` list (and params), every step appends its x_pos, action, Q-values and
    whether the action was off the greedy one. The network follows the params: the
    paper's head or the dueling one (Wang et al. 2016), read from their layer names.
    """
    n = int(env.action_space.n)
    network = q_network(n, head_of(params).dueling) if params is not None else None
    act = make_policy(network.apply) if params is not None else None
    q_values = jax.jit(network.apply) if trace is not None and params is not None else None
    key, rng = jax.random.key(seed), np.random.default_rng(seed)
    rows = []
    t = 0
    for episode in range(episodes):
        obs, info = env.reset(seed=seed + episode)
        if recorder is not None:
            recorder.add(env.frames)
        reward, max_x, length, done = 0.0, int(info["x_pos"]), 0, False
        while not done:
            if act is None:
                action = int(rng.integers(n))
            else:
                action = int(act(params, obs[None], epsilon, jax.random.fold_in(key, t))[0])
            if q_values is not None:
                q = np.asarray(q_values(params, obs[None])[0])
                trace.append({"episode": episode + 1, "step": length, "x_pos": int(info["x_pos"]),
                              "action": action, "explored": int(action != int(q.argmax())), "q": q.tolist()})
            obs, r, terminated, truncated, info = env.step(action)
            if recorder is not None:
                recorder.add(env.frames)
            reward, max_x, length, t = reward + r, max(max_x, int(info["x_pos"])), length + 1, t + 1
            done = terminated or truncated
        rows.append({"reward": reward, "max_x_pos": max_x, "flag_get": bool(info["flag_get"]), "length": length})
        if progress is not None:
            progress(f"episode {episode + 1}/{episodes}: reward {reward:.0f}, max x_pos {max_x}, "
                     f"{'flag' if info['flag_get'] else 'no flag'}, {length} steps")
    xs = [r["max_x_pos"] for r in rows]
    return {
        "policy": "random" if params is None else "params",
        "epsilon": None if params is None else epsilon,
        "episodes": episodes,
        "win_rate": float(np.mean([r["flag_get"] for r in rows])),
        "mean_max_x_pos": float(np.mean(xs)),
        "max_max_x_pos": int(np.max(xs)),
        "mean_reward": float(np.mean([r["reward"] for r in rows])),
        "per_episode": rows,
    }
