"""The replay buffer of preallocated arrays (paper section 3.4)."""

import numpy as np
import pytest

from jax_mario.replay.buffer import ReplayBuffer, transition_bytes

SHAPE = (4, 6, 6)


def filled(capacity=5, n=7, seed=0):
    """Transition k has obs k, action k, reward k / 10, next obs k + 1, done k % 2."""
    buf = ReplayBuffer(capacity, SHAPE, seed)
    for k in range(n):
        buf.add(np.full(SHAPE, k, np.uint8), k, k / 10, np.full(SHAPE, k + 1, np.uint8), k % 2 == 1)
    return buf


def test_ring_overwrites_the_oldest():
    buf = filled(capacity=5, n=7)
    assert len(buf) == 5 and buf.index == 2
    assert buf.action.tolist() == [5, 6, 2, 3, 4]
    assert (buf.obs[0] == 5).all() and (buf.next_obs[1] == 7).all()


def test_sample_uses_the_same_indices_for_every_array():
    buf = filled(capacity=50, n=30)
    batches = [buf.sample(25) for _ in range(8)]
    assert all(batch.weight is None for batch in batches)  # uniform replay: no importance weights
    b = type(batches[0])(*(np.concatenate(arrays) for arrays in list(zip(*batches))[:6]))  # weight, demo: None
    k = b.action
    assert k.max() < 30  # only the filled part
    assert (b.obs == k[:, None, None, None]).all()
    assert (b.next_obs == k[:, None, None, None] + 1).all()
    np.testing.assert_allclose(b.reward, k / 10, rtol=1e-6)
    np.testing.assert_array_equal(b.done, k % 2)
    assert len(np.unique(k)) > 20  # it draws across the buffer


def test_dtypes():
    b = filled().sample(4)
    assert (b.obs.dtype, b.next_obs.dtype, b.action.dtype, b.reward.dtype, b.done.dtype) == (
        np.uint8, np.uint8, np.int32, np.float32, np.float32,
    )


def test_error_before_a_batch():
    buf = filled(capacity=10, n=3)
    with pytest.raises(ValueError, match="batch of 4 .* holding 3"):
        buf.sample(4)
    assert buf.sample(3).obs.shape == (3, *SHAPE)


def test_sampling_is_reproducible_with_a_seed():
    a, b, c = filled(seed=1), filled(seed=1), filled(seed=2)
    draws = [[buf.sample(5).action for _ in range(3)] for buf in (a, b, c)]
    assert all(np.array_equal(x, y) for x, y in zip(draws[0], draws[1]))
    assert not all(np.array_equal(x, y) for x, y in zip(draws[0], draws[2]))


def test_memory_is_reported_and_checked():
    assert transition_bytes((4, 84, 84)) * 30_000 == pytest.approx(1.69e9, rel=0.01)
    assert filled(capacity=5).nbytes == 5 * transition_bytes(SHAPE)
    with pytest.raises(MemoryError, match="lower --buffer-size"):
        ReplayBuffer(10**9, (4, 84, 84), 0)


def test_n_step_window_by_hand():
    from jax_mario.replay.buffer import NStepWindow

    w = NStepWindow(3, 0.5)
    assert w.push("s0", 0, 1.0, "s1", False, False) == []
    assert w.push("s1", 1, 2.0, "s2", False, False) == []
    # s0: 1 + 0.5 * 2 + 0.25 * 4 = 3, bootstrapping from s3 with gamma ** 3
    assert w.push("s2", 2, 4.0, "s3", False, False) == [("s0", 0, 3.0, "s3", False, 3)]
    # the episode ends at s4: the window flushes with shorter horizons, all done
    assert w.push("s3", 3, 8.0, "s4", True, False) == [
        ("s1", 1, 2.0 + 2.0 + 2.0, "s4", True, 3),
        ("s2", 2, 4.0 + 4.0, "s4", True, 2),
        ("s3", 3, 8.0, "s4", True, 1),
    ]
    assert not w.items
    # a truncated episode flushes too but keeps bootstrapping
    w.push("t0", 0, 1.0, "t1", False, False)
    assert w.push("t1", 1, 1.0, "t2", False, True) == [("t0", 0, 1.5, "t2", False, 2), ("t1", 1, 1.0, "t2", False, 1)]


def test_one_step_window_passes_through():
    from jax_mario.replay.buffer import NStepWindow

    w = NStepWindow(1, 0.9)
    assert w.push("s0", 4, -2.5, "s1", False, False) == [("s0", 4, -2.5, "s1", False, 1)]
    assert w.push("s1", 0, 15.0, "s2", True, False) == [("s1", 0, 15.0, "s2", True, 1)]


def test_the_host_side_parts_import_no_jax():
    """Replay, priorities, restarts, the demonstration (search, store, backward curriculum), the
    evaluation curve's statistics, the component factory, the config, the run directory, the
    CLI, the sweep's driver and the reading of finished runs (compare.py) are numpy on the host:
    importing them must not load JAX (a fresh interpreter, as a process actor or the sweep driver is;
    a bad flag is reported before JAX starts, and compare.py reads logs without starting it)."""
    import subprocess
    import sys

    modules = ["replay.batch", "replay.sumtree", "replay.buffer", "replay.frames", "replay.prioritized",
               "starts.frontier", "training.build", "config", "storage.rundir", "cli.common", "presets",
               "bench.runs", "analysis.episode_stats", "analysis.compare_figure", "experiments.compare",
               "experiments.grid", "cli.sweep", "experiments.sweep", "analysis.eval_stats", "demo.search",
               "replay.demonstration", "starts.backward", "starts.level_start", "learner.schedules", "envs.sticky",
               "storage.files", "cli.train", "cli.compare", "training.demo_anneal"]
    code = ("import sys\n" + "".join(f"import jax_mario.{m}\n" for m in modules)
            + "print(sorted({m.split('.')[0] for m in sys.modules} & {'jax', 'jaxlib', 'flax', 'optax'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
