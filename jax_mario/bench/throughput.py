"""Throughput benchmarks: the learner's updates/s and parallel actors' agent steps/s.

Each figure comes with a reference measured in the same run (see jax_mario.cli.bench).
"""

from __future__ import annotations

import functools
import time

import numpy as np


def _time_per_call(fn, calls: int) -> float:
    """Seconds per call of ``fn`` (which blocks until its result is ready), best of three rounds."""
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def filled_stacks(capacity: int, pool: np.ndarray, length: int = 200):
    """A full ReplayBuffer of ``capacity`` transitions of the ``pool``'s stacks, in episodes of ``length``."""
    from jax_mario.replay.buffer import ReplayBuffer

    buf, following = ReplayBuffer(capacity, pool.shape[1:], 0), np.roll(pool, -1, axis=0)
    for start in range(0, capacity, len(pool)):  # in slices of the pool: no temporary of the whole
        stop = min(start + len(pool), capacity)
        buf.obs[start:stop], buf.next_obs[start:stop] = pool[:stop - start], following[:stop - start]
    t = np.arange(capacity)
    buf.action[:] = np.random.default_rng(0).integers(5, size=capacity)
    buf.reward[:], buf.done[:], buf.horizon[:] = 1.0, t % length == length - 1, 1
    buf.size, buf.index = capacity, 0
    return buf


def filled_frames(capacity: int, pool: np.ndarray, length: int = 200):
    """A full FrameReplayBuffer of ``capacity`` transitions in episodes of ``length`` steps, its arrays
    written as ``record`` would write them but vectorised (a million records take a minute)."""
    from jax_mario.replay.frames import FrameReplayBuffer

    buf = FrameReplayBuffer(capacity, pool.shape[1:], 0)
    t = np.arange(capacity)
    episode, step = t // length, t % length
    buf.obs_frame[:] = episode * (length + 1) + step  # an episode of T steps has T + 1 frames
    buf.next_frame[:] = buf.obs_frame + 1
    buf.written = int(buf.next_frame[-1]) + 1
    if buf.written > buf.frames_capacity:
        raise ValueError(f"episodes of {length} steps need more frames than the buffer keeps")
    k = np.arange(buf.written)
    buf.prev[:buf.written] = np.where(k % (length + 1) == 0, k, k - 1)
    frames, whole = pool[:, -1], buf.written // len(pool) * len(pool)
    buf.frames[:whole].reshape(-1, *frames.shape)[:] = frames  # in place: no 7.5 GB temporary
    buf.frames[whole:buf.written] = frames[:buf.written - whole]
    buf.action[:] = np.random.default_rng(0).integers(5, size=capacity)
    buf.reward[:], buf.done[:], buf.horizon[:] = 1.0, step == length - 1, 1
    buf.size, buf.index = capacity, 0
    return buf


def _prioritized_seconds(buf, td, size: int = 32, calls: int = 200) -> float:
    """Seconds per prioritized batch: writing the last call's ``size`` priorities, then the
    stratified draw, the weights and the gather, with priorities spread over a range of 1,000."""
    buf.tree.load(np.random.default_rng(1).random(buf.capacity) + 1e-3)  # a full buffer
    buf.sample(size)

    def one():
        buf.update_priorities(td)
        buf.sample(size)

    return _time_per_call(one, calls)


def bench_learner(calls: int = 20, k: int = 8, progress=print, big: int = 1_000_000, capacity: int = 30_000,
                  features: tuple | None = None) -> dict:
    """Updates/s at batch 32 and 256, replay sampling (uniform and prioritized, from buffers of ``capacity``
    transitions, the paper's 30,000, and from a frame buffer of ``big``) as a share of an update, and
    K updates per jitted call against K separate calls; each figure next to its reference. ``features``:
    the network's sizes (None: the paper's CNN)."""
    import jax

    from jax_mario.learner.networks import NATURE
    from jax_mario.learner.updates import create_state, update, update_many
    from jax_mario.replay.batch import stack
    from jax_mario.replay.prioritized import PrioritizedReplay

    rng = np.random.default_rng(0)
    pool = rng.integers(0, 256, (64, 4, 84, 84), dtype=np.uint8)
    buffers = {"stacks": filled_stacks(capacity, pool), "frames": filled_frames(capacity, pool)}
    state = create_state(jax.random.key(0), 5, "ddqn", features=features or NATURE)
    result = {"benchmark": "learner", "device": str(jax.devices()[0]), "calls": calls, "k": k}

    def step(batch):
        nonlocal state
        state, m = update(state, batch)
        jax.block_until_ready(m)

    for size in (32, 256):
        batch = buffers["stacks"].sample(size)
        step(batch)  # compile
        seconds = _time_per_call(lambda: step(batch), max(2, calls * 32 // size))
        result[f"updates_per_s_batch{size}"] = 1 / seconds
        progress(f"  batch {size}: {1 / seconds:.1f} updates/s")
    update_s = 1 / result["updates_per_s_batch32"]
    for name, buf in buffers.items():
        sample_s = _time_per_call(lambda: buf.sample(32), 200)
        result[f"sample_ms_{name}"] = 1e3 * sample_s
        result[f"sample_share_{name}"] = sample_s / update_s
    td = jax.numpy.asarray(rng.random(32, np.float32))  # |TD errors| as update() hands them: on the device
    for name, buf in buffers.items():
        sample_s = _prioritized_seconds(PrioritizedReplay(buf), td)
        result[f"prioritized_sample_ms_{name}"] = 1e3 * sample_s
        result[f"prioritized_share_{name}"] = sample_s / update_s
    # The same from a frame buffer of `big` transitions: the tree is log2(big) levels deep and the
    # gathered frames are spread over gigabytes, not a cache's worth.
    result["big"] = big
    figures = ("sample_ms", "sample_share", "prioritized_sample_ms", "prioritized_share")
    result.update({f"{key}_frames_big": None for key in figures})
    try:
        big_buf = filled_frames(big, pool) if big else None
    except MemoryError as e:
        progress(f"  no sampling figures from {big:,} transitions: {e}")
        big_buf = None
    if big_buf is not None:
        uniform_s = _time_per_call(lambda: big_buf.sample(32), 200)
        prioritized_s = _prioritized_seconds(PrioritizedReplay(big_buf), td)
        values = (1e3 * uniform_s, uniform_s / update_s, 1e3 * prioritized_s, prioritized_s / update_s)
        result.update({f"{key}_frames_big": value for key, value in zip(figures, values)})
        del big_buf  # 7.5 GB for a million
    stacked = stack([buffers["stacks"].sample(32) for _ in range(k)])
    singles = [buffers["stacks"].sample(32) for _ in range(k)]

    def many():
        nonlocal state
        state, m = update_many(state, stacked)
        jax.block_until_ready(m)

    many()  # compile
    # The headline: the largest share of an update that drawing a batch takes, of every layout measured.
    result["ratio"] = max(v for k, v in result.items() if "share" in k and v is not None)
    result["k_separate_s"] = _time_per_call(lambda: [step(b) for b in singles], max(1, calls // k))
    result["k_scanned_s"] = _time_per_call(many, max(1, calls // k))
    result["scan_gain"] = result["k_separate_s"] / result["k_scanned_s"]
    return result


def print_learner(res: dict) -> None:
    print(f"learner benchmark on {res['device']}: double-DQN updates of the paper's CNN, best of 3 rounds")
    print(f"  batch 32: {res['updates_per_s_batch32']:8.1f} updates/s   (reference)")
    print(f"  batch 256: {res['updates_per_s_batch256']:7.1f} updates/s   "
          f"{res['updates_per_s_batch256'] * 256 / (res['updates_per_s_batch32'] * 32):.2f}x the transitions/s")
    for name in ("stacks", "frames"):
        print(f"  sampling a batch of 32 ({name} replay): {res[f'sample_ms_{name}']:.2f} ms = "
              f"{100 * res[f'sample_share_{name}']:.1f} % of an update")
    for name in ("stacks", "frames"):
        print(f"  prioritized, 32 priorities written + a batch of 32 ({name} replay): "
              f"{res[f'prioritized_sample_ms_{name}']:.2f} ms = "
              f"{100 * res[f'prioritized_share_{name}']:.1f} % of an update")
    if res.get("sample_ms_frames_big") is not None:
        print(f"  from {res['big']:,} transitions (frames replay): uniform {res['sample_ms_frames_big']:.2f} ms = "
              f"{100 * res['sample_share_frames_big']:.1f} %, prioritized "
              f"{res['prioritized_sample_ms_frames_big']:.2f} ms = "
              f"{100 * res['prioritized_share_frames_big']:.1f} % of an update")
    print(f"  {res['k']} updates per jitted call (lax.scan): {res['k_scanned_s'] * 1e3:.0f} ms against "
          f"{res['k_separate_s'] * 1e3:.0f} ms for {res['k']} calls: gain {res['scan_gain']:.2f}x")


def bench_actors(n: int = 2, steps: int = 600, progress=print) -> dict:
    """Agent steps/s of N environments in threads and in processes against one environment,
    with batched epsilon-greedy action selection through the paper's CNN on every step."""
    import jax

    from jax_mario.config import ACTORS
    from jax_mario.envs.actors import make_actors
    from jax_mario.envs.mario import make_env
    from jax_mario.learner.networks import init_params, q_network
    from jax_mario.learner.policy import make_stepped_policy

    act = make_stepped_policy(q_network(5).apply)
    params = init_params(jax.random.key(0), 5)
    key = jax.random.key(1)

    def run(actors, count: int) -> float:
        obs = actors.reset(seed=0)
        act(params, obs, 1.0, key, 0).block_until_ready()  # compile for this batch size
        start, t = time.perf_counter(), 0
        while t < steps:
            actions = np.asarray(act(params, obs, 1.0, key, t))
            _, obs, *_ = actors.step(actions)
            t += count
        return t / (time.perf_counter() - start)

    result = {"benchmark": "actors", "num_envs": n, "steps": steps}
    with_one = make_actors("threads", make_env, 1)
    result["one_env_steps_per_s"] = run(with_one, 1)
    with_one.close()
    progress(f"  1 environment: {result['one_env_steps_per_s']:.0f} agent steps/s")
    for kind in ACTORS:
        actors = make_actors(kind, make_env, n)
        result[f"{kind}_steps_per_s"] = run(actors, n)
        actors.close()
        result[f"{kind}_ratio"] = result[f"{kind}_steps_per_s"] / result["one_env_steps_per_s"]
        progress(f"  {n} {kind}: {result[f'{kind}_steps_per_s']:.0f} agent steps/s")
    result["best"] = max(ACTORS, key=lambda k: result[f"{k}_steps_per_s"])
    result["ratio"] = result[f"{result['best']}_ratio"]  # the headline: the faster kind against one environment
    return result


def print_actors(res: dict) -> None:
    print(f"actors benchmark: {res['num_envs']} environments of 1-1 with random actions chosen through the "
          f"CNN, {res['steps']} agent steps each")
    print(f"  1 environment                  {res['one_env_steps_per_s']:7.0f} agent steps/s   (reference)")
    for kind in ("threads", "processes"):
        print(f"  {res['num_envs']} environments, {kind:<10}    {res[f'{kind}_steps_per_s']:7.0f} agent steps/s   "
              f"ratio {res[f'{kind}_ratio']:.2f}")
    print(f"  faster: {res['best']}")


def _steps_per_s(step, count, steps: int, finish=lambda: None) -> float:
    """Steps/s of ``step()`` (``count()`` reads the steps so far) over ``steps`` steps, ``finish()``
    (waiting for work still in flight) inside the timing."""
    start, first = time.perf_counter(), count()
    while count() - first < steps:
        step()
    finish()
    return (count() - first) / (time.perf_counter() - start)


def bench_train(n: int = 1, kind: str = "threads", train_every: int = 1, steps: int = 300, rounds: int = 2,
                progress=print) -> dict:
    """End-to-end agent steps/s of the real training loop, overlapped and sequential, against
    the bound min(actors' steps/s, learner's updates/s x train_every), all measured in this run
    on the same environments, policy, params and replay buffer."""
    import tempfile
    from pathlib import Path

    import jax

    from jax_mario.config import Config
    from jax_mario.envs.actors import make_actors
    from jax_mario.learner.updates import update
    from jax_mario.training.build import make_environment
    from jax_mario.training.trainer import Trainer

    loops = ("overlapped", "sequential")
    config = Config(num_envs=n, actors=kind, train_every=train_every, buffer_size=5000, learning_starts=64,
                    checkpoint_every=10**9)
    result = {"benchmark": "train", "device": str(jax.devices()[0]), "num_envs": n, "actors": kind,
              "train_every": train_every, "steps": steps, "rounds": rounds}
    with tempfile.TemporaryDirectory() as tmp:
        trainers = {loop: Trainer(config.replace(loop=loop), Path(tmp) / loop, progress_bar=False)
                    for loop in loops}
        for t in trainers.values():  # past learning_starts, every function compiled
            _steps_per_s(t.step, lambda t=t: t.p.steps, 200)
        ref = trainers["sequential"]
        actors = make_actors(kind, functools.partial(make_environment, config), n)
        obs = actors.reset(seed=0)

        def act_and_step():
            nonlocal obs
            agent = ref.agent
            _, obs, *_ = actors.step(np.asarray(agent.policy(agent.acting, obs, 0.02, agent.act_key, actors_steps[0])))
            actors_steps[0] += n

        def learn():
            nonlocal state
            state, m = update(state, ref.replay.sample(config.batch_size))
            jax.block_until_ready(m)
            learner_steps[0] += 1

        actors_steps, learner_steps, state = [0], [0], ref.learner
        names = ["actors_steps_per_s", "learner_updates_per_s", *(f"{loop}_steps_per_s" for loop in loops)]
        best = dict.fromkeys(names, 0.0)
        updates = steps // (4 * train_every) + 10
        for r in range(rounds):
            figures = {"actors_steps_per_s": _steps_per_s(act_and_step, lambda: actors_steps[0], steps),
                       "learner_updates_per_s": _steps_per_s(learn, lambda: learner_steps[0], updates)}
            for loop, t in trainers.items():
                figures[f"{loop}_steps_per_s"] = _steps_per_s(t.step, lambda t=t: t.p.steps, steps,
                                                             lambda t=t: jax.block_until_ready(t.learner.params))
            best = {k: max(v, figures[k]) for k, v in best.items()}
            progress(f"  round {r + 1}/{rounds}: " + ", ".join(f"{k} {v:.1f}" for k, v in figures.items()))
        actors.close()
        for t in trainers.values():
            t.close()
    result.update(best)
    learner_steps_per_s = best["learner_updates_per_s"] * train_every
    result["bound_steps_per_s"] = min(best["actors_steps_per_s"], learner_steps_per_s)
    # Acting and learning one after the other on the same cores: the harmonic combination.
    result["in_turn_steps_per_s"] = 1 / (1 / best["actors_steps_per_s"] + 1 / learner_steps_per_s)
    for loop in loops:
        result[f"{loop}_ratio"] = result[f"{loop}_steps_per_s"] / result["bound_steps_per_s"]
    # The headline: the default loop against the bound; and against the honest ceiling of a CPU
    # whose cores both parts share, acting and learning in turn.
    result["ratio"] = result[f"{Config.loop}_ratio"]
    result["in_turn_ratio"] = result[f"{Config.loop}_steps_per_s"] / result["in_turn_steps_per_s"]
    return result


def print_train(res: dict) -> None:
    print(f"train benchmark on {res['device']}: the training loop on 1-1, {res['num_envs']} environment(s) "
          f"({res['actors']}), one update per {res['train_every']} agent step(s), best of {res['rounds']} rounds")
    print(f"  actors alone (acting + stepping)       {res['actors_steps_per_s']:7.1f} agent steps/s")
    print(f"  learner alone (sampling + update)      {res['learner_updates_per_s']:7.1f} updates/s "
          f"= {res['learner_updates_per_s'] * res['train_every']:.1f} agent steps/s")
    print(f"  bound: the slower of the two           {res['bound_steps_per_s']:7.1f} agent steps/s   (reference)")
    print(f"  the two in turn on the same cores      {res['in_turn_steps_per_s']:7.1f} agent steps/s   "
          f"ratio {res['in_turn_steps_per_s'] / res['bound_steps_per_s']:.2f}")
    for loop in ("overlapped", "sequential"):
        chosen = "   (the default)" if loop == "overlapped" else "   (the paper's order)"
        print(f"  training loop, {loop:<10}              {res[f'{loop}_steps_per_s']:7.1f} agent steps/s   "
              f"ratio {res[f'{loop}_ratio']:.2f}{chosen}")
