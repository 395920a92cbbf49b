"""Several environments stepped in parallel: threads, or subprocess workers.

nes-py's native frame advance releases the GIL, so N threads, each stepping its own
environment, can use N cores; the alternative is one process per environment, which
preprocesses inside the worker and hands back only the (4, 84, 84) stack through shared
memory. ``bin/bench.py actors`` measures both against one environment.

Both return, per step, the observations to act on next (an environment whose episode
ended is reset at once) and the true next observations, which the replay buffer needs.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from concurrent.futures import ThreadPoolExecutor
from multiprocessing import shared_memory

import numpy as np

from jax_mario.config import ACTORS
from jax_mario.envs.sticky import unpack


class ActorError(RuntimeError):
    """An environment's worker process died; the caller's state is as of the last full step."""


def _execute(env, code: int):
    """``env.step`` of an executed step: an action, or an action with its onset delayed (sticky
    training at the frame, packed in one int: jax_mario.envs.sticky.pack)."""
    action, delay = unpack(int(code), env.action_space.n)
    return env.step(action, delay) if delay else env.step(action)


def _step_one(env, action):
    obs, reward, terminated, truncated, info = _execute(env, action)
    reset_obs = env.reset()[0] if terminated or truncated else obs
    return obs, reset_obs, reward, terminated, truncated, info


def _replay(env, seed: int | None, actions) -> np.ndarray:
    """Reset, then take ``actions``: the emulator is deterministic, so this rebuilds an episode
    under way exactly (its frame stack and reward trackers too); return its observation."""
    obs = env.reset(seed=seed)[0]
    for a in actions:
        obs = _execute(env, a)[0]
    return obs


def _restore(env, saves: dict, key, path, after=()):
    """Return env to the save state ``saves[key]``, or, if this process has none, to the end of
    ``path`` by replaying it from the level start (and keep that state); then take the actions
    ``after`` (a perturbed start). ``(obs, info)``, ``info["after"]`` the number of ``after`` taken:
    all of them, or 0 when they ended the episode (then the saved state itself is the start)."""
    if key not in saves:
        _replay(env, None, path)
        saves[key] = env.snapshot()
    obs, info = env.restore(saves[key])
    for a in after:
        obs, _, terminated, truncated, info = _execute(env, a)
        if terminated or truncated:  # a perturbation that ends the episode starts nothing
            obs, info = env.restore(saves[key])
            return obs, {**info, "after": 0}
    return obs, {**info, "after": len(after)}


def _seed(seed: int | None, index: int) -> int | None:
    return None if seed is None else seed + index


class ThreadActors:
    """N environments, each stepped by its own thread (one environment: in the calling thread)."""

    def __init__(self, make_env, n: int):
        self.envs = [make_env() for _ in range(n)]
        self.pool = ThreadPoolExecutor(max_workers=n) if n > 1 else None
        self.saves = {}  # save states by key (frontier restarts), shared: the threads are one process

    def save(self, index: int, key) -> None:
        """Keep environment ``index``'s current state (between steps) under ``key``."""
        self.saves[key] = self.envs[index].snapshot()

    def forget(self, index: int, key) -> None:
        self.saves.pop(key, None)

    def restore(self, index: int, key, path, after=()):
        """Put environment ``index`` in the state saved under ``key``, then take ``after`` (see
        :func:`_restore`); ``(obs, info)``."""
        return _restore(self.envs[index], self.saves, key, path, after)

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset every environment, the i-th with ``seed + i``; return the stacked observations."""
        return np.stack([env.reset(seed=_seed(seed, i))[0] for i, env in enumerate(self.envs)])

    def replay(self, index: int, seed: int | None, actions) -> np.ndarray:
        """Rebuild environment ``index``'s episode under way from its actions (see :func:`_replay`)."""
        return _replay(self.envs[index], _seed(seed, index), actions)

    def step(self, actions):
        """(next obs, obs to act on, rewards, terminated, truncated, infos), one entry per environment."""
        actions = [int(a) for a in actions]
        if self.pool is None:
            results = [_step_one(self.envs[0], actions[0])]
        else:
            results = list(self.pool.map(_step_one, self.envs, actions))
        next_obs, obs, rewards, term, trunc, infos = zip(*results)
        return np.stack(next_obs), np.stack(obs), np.array(rewards), np.array(term), np.array(trunc), list(infos)

    def close(self) -> None:
        """Close every environment; closing again does nothing."""
        if self.pool is not None:
            self.pool.shutdown()
        for env in self.envs:
            env.close()
        self.envs, self.pool = [], None


def _worker(make_env, shm_name: str, index: int, shape, conn) -> None:
    """A subprocess's loop: step on request, write both stacks into shared memory, reply with the rest."""
    # Ctrl-C reaches the whole process group: the parent stops at a step boundary, checkpoints
    # and then closes the workers, which must still be there to answer.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    shm = shared_memory.SharedMemory(name=shm_name)
    slots = np.ndarray((2, *shape), np.uint8, buffer=shm.buf, offset=index * 2 * int(np.prod(shape)))
    env = make_env()
    saves = {}  # this worker's save states by key: each worker keeps its own
    try:
        while True:
            command, value = conn.recv()
            if command == "save":
                saves[value] = env.snapshot()
                conn.send(None)
            elif command == "forget":
                saves.pop(value, None)
                conn.send(None)
            elif command == "restore":
                slots[1], info = _restore(env, saves, *value)
                conn.send(info)
            elif command == "reset":
                slots[1] = env.reset(seed=value)[0]
                conn.send(None)
            elif command == "replay":
                slots[1] = _replay(env, *value)
                conn.send(None)
            elif command == "step":
                next_obs, obs, reward, terminated, truncated, info = _step_one(env, value)
                slots[0], slots[1] = next_obs, obs
                conn.send((reward, terminated, truncated, info))
            else:
                break
    finally:
        env.close()
        shm.close()


class ProcessActors:
    """N environments in N worker processes (spawned: forking a JAX process is unsafe)."""

    def __init__(self, make_env, n: int, obs_shape=(4, 84, 84)):
        self.n, self.shape = n, tuple(obs_shape)
        size = n * 2 * int(np.prod(self.shape))
        self.shm = shared_memory.SharedMemory(create=True, size=size)
        self.slots = np.ndarray((n, 2, *self.shape), np.uint8, buffer=self.shm.buf)
        ctx = mp.get_context("spawn")
        self.conns, self.procs = [], []
        for i in range(n):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(make_env, self.shm.name, i, self.shape, child), daemon=True)
            proc.start()
            self.conns.append(parent)
            self.procs.append(proc)

    def _ask(self, requests: dict[int, tuple]) -> list:
        """Send each worker its request, then collect the replies in order."""
        try:
            if all(self.procs[i].is_alive() for i in requests):  # else fail before writing to a closed pipe
                for i, request in requests.items():
                    self.conns[i].send(request)
                return [self.conns[i].recv() for i in requests]
        except (EOFError, OSError):
            pass
        dead = [f"{i} (exit code {p.exitcode})" for i, p in enumerate(self.procs) if not p.is_alive()]
        raise ActorError(f"environment worker process {', '.join(dead) or '?'} died")

    def reset(self, seed: int | None = None) -> np.ndarray:
        self._ask({i: ("reset", _seed(seed, i)) for i in range(self.n)})
        return self.slots[:, 1].copy()

    def replay(self, index: int, seed: int | None, actions) -> np.ndarray:
        self._ask({index: ("replay", (_seed(seed, index), [int(a) for a in actions]))})
        return self.slots[index, 1].copy()

    def save(self, index: int, key) -> None:
        self._ask({index: ("save", key)})

    def forget(self, index: int, key) -> None:
        self._ask({index: ("forget", key)})

    def restore(self, index: int, key, path, after=()):
        (info,) = self._ask({index: ("restore", (key, [int(a) for a in path], [int(a) for a in after]))})
        return self.slots[index, 1].copy(), info

    def step(self, actions):
        replies = self._ask({i: ("step", int(a)) for i, a in enumerate(actions)})
        rewards, term, trunc, infos = zip(*replies)
        return (self.slots[:, 0].copy(), self.slots[:, 1].copy(), np.array(rewards), np.array(term),
                np.array(trunc), list(infos))

    def close(self) -> None:
        """Stop the workers and free the shared memory; closing again does nothing."""
        for conn, proc in zip(self.conns, self.procs):
            if proc.is_alive():
                try:
                    conn.send(("close", None))
                except OSError:  # it died just now
                    pass
        for proc in self.procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()
        if self.conns:
            self.slots = None
            self.shm.close()
            self.shm.unlink()
        self.conns, self.procs = [], []


def make_actors(kind: str, make_env, n: int, obs_shape=(4, 84, 84)):
    """N environments from ``make_env`` (a picklable callable, for processes) stepped as ``kind``."""
    if kind not in ACTORS:
        raise ValueError(f"unknown actors {kind!r}: valid choices are {', '.join(map(repr, ACTORS))}")
    return ThreadActors(make_env, n) if kind == "threads" else ProcessActors(make_env, n, obs_shape)
