"""Proportional prioritized replay (Schaul et al. 2016) around both buffers, checked against hand-computed
numbers; the uniform path unchanged; exact resume of a prioritized training run."""

import json

import numpy as np
import pytest
import runs

from jax_mario.cli.train import train_main
from jax_mario.config import Config
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.replay.frames import FrameReplayBuffer
from jax_mario.replay.prioritized import (
    PrioritizedReplay,
    annealed_beta,
    importance_weights,
    stratified_prefix_sums,
)
from jax_mario.storage.chunkstore import read_array
from jax_mario.training.build import make_replay

SHAPE = (4, 6, 6)
EPS = 1e-6
LAYOUTS = {"stacks": ReplayBuffer, "frames": FrameReplayBuffer}


def added(n, capacity=None, seed=0, **prio) -> PrioritizedReplay:
    """A prioritized ReplayBuffer holding transitions 0..n-1, transition k with action k."""
    buf = PrioritizedReplay(ReplayBuffer(capacity or n, SHAPE, seed), eps=EPS, **prio)
    for k in range(n):
        buf.add(np.full(SHAPE, k % 256, np.uint8), k, 0.0, np.full(SHAPE, k % 256, np.uint8), False)
    return buf


def episode(r, length):
    """A reset stack and ``length`` steps (each a new frame pushed onto the stack), the last terminal."""
    stack = np.stack([r.integers(0, 256, SHAPE[1:], dtype=np.uint8)] * SHAPE[0])
    first, steps = stack, []
    for t in range(length):
        stack = np.concatenate([stack[1:], r.integers(0, 256, (1, *SHAPE[1:]), dtype=np.uint8)])
        steps.append((stack, t == length - 1))
    return first, steps


def fed(buf, episodes: int = 10, length: int = 6, seed: int = 0):
    """Feed episodes of ``length`` steps; the action of the k-th step overall is k (mod 1000)."""
    r, k = np.random.default_rng(seed), 0
    for _ in range(episodes):
        first, steps = episode(r, length)
        buf.begin_episode(first)
        for stack, last in steps:
            buf.record(k % 1000, 1.0, stack, last, False)
            k += 1
    return buf


# -- the pieces, by hand --------------------------------------------------------------------


def test_importance_weights_by_hand():
    # P = .1 .2 .3 .4 of N = 4: w = (4 P)^-beta / max w = (P / .1)^-beta, i.e. 1, 2^-b, 3^-b, 4^-b.
    np.testing.assert_allclose(importance_weights([0.1, 0.2, 0.3, 0.4], 4, 0.4),
                               [1.0, 0.757858, 0.644394, 0.574349], rtol=1e-6)
    np.testing.assert_allclose(importance_weights([0.1, 0.2, 0.3, 0.4], 4, 1.0), [1.0, 0.5, 1 / 3, 0.25], rtol=1e-6)
    np.testing.assert_array_equal(importance_weights([0.3, 0.2], 4, 0.0), [1.0, 1.0])
    assert importance_weights([0.5], 2, 0.7).dtype == np.float32


def test_beta_is_annealed_linearly_to_one():
    assert [annealed_beta(0.4, t, 10) for t in (0, 5, 10, 20)] == [0.4, 0.7, 1.0, 1.0]
    buf = fed(PrioritizedReplay(ReplayBuffer(50, SHAPE, 0), beta=0.4, beta_steps=10), episodes=1, length=5)
    assert buf.steps == 5 and buf.beta == pytest.approx(0.7)


def test_stratified_draws_one_in_each_segment():
    u = stratified_prefix_sums(8.0, 4, np.random.default_rng(0))
    r = np.random.default_rng(0).random(4)
    np.testing.assert_array_equal(u, (np.arange(4) + r) * 2.0)
    assert (np.floor(u / 2.0) == np.arange(4)).all()


def test_sampled_weights_by_hand():
    buf = added(4, beta=0.4)
    buf.tree.set(np.arange(4), [1.0, 2.0, 3.0, 4.0])  # P = .1 .2 .3 .4
    by_hand = np.array([1.4427, 1.09336, 0.929667, 0.828614])  # (4 P)^-0.4
    for _ in range(10):
        b = buf.sample(4)
        np.testing.assert_allclose(b.weight, by_hand[b.action] / by_hand[b.action].max(), rtol=1e-5)


def test_sampled_frequencies_follow_the_priorities():
    """40,000 draws of leaves 1 2 3 4 0 6 .5 1.5 (total 18): each leaf's count within 5 standard deviations of
    n P(i). A batch's count of a leaf is a sum of independent Bernoullis, one per segment, whose variance
    is at most B P (1 - P) (Cauchy-Schwarz); batches are independent, so the multinomial sd
    sqrt(n P (1 - P)) bounds the spread and 5 sd fail by chance with probability about 1e-6 (normal
    tails, n large). The zero leaf is never drawn."""
    buf = added(8, seed=3)
    p = np.array([1.0, 2.0, 3.0, 4.0, 0.0, 6.0, 0.5, 1.5])
    buf.tree.set(np.arange(8), p)
    draws = np.concatenate([buf.sample(8).action for _ in range(5000)])
    counts, n, prob = np.bincount(draws, minlength=8), len(draws), p / p.sum()
    assert counts[4] == 0
    sd = np.sqrt(n * prob * (1 - prob))
    assert (np.abs(counts - n * prob) <= 5 * sd).all(), (counts, n * prob, sd)
    # Equal priorities and B = N: one draw a segment is each transition exactly once.
    even = added(8)
    for _ in range(5):
        assert sorted(even.sample(8).action.tolist()) == list(range(8))


# -- priorities in and out -------------------------------------------------------------------


def test_update_priorities_is_written_at_the_next_sample_only():
    buf = added(4, alpha=0.6)
    first = buf.sample(4)
    np.testing.assert_array_equal(first.action, [0, 1, 2, 3])  # equal priorities: one per segment
    np.testing.assert_array_equal(first.weight, np.ones(4, np.float32))
    td = np.array([9.0, 0.0, 0.0, 0.0], np.float32)
    buf.update_priorities(td)
    np.testing.assert_array_equal(buf.tree.leaves(), np.ones(4))  # pending: not yet written
    second = buf.sample(4)
    # Written before this draw: leaf 0 holds (9 + eps)^0.6 = 3.74 of 3.74 + 3 eps^0.6, every segment.
    np.testing.assert_allclose(buf.tree.leaves(), (td.astype(float) + EPS) ** 0.6, rtol=1e-12)
    np.testing.assert_array_equal(second.action, [0, 0, 0, 0])
    assert buf.max_priority == pytest.approx(9 + EPS, rel=1e-12)


def test_k_batches_of_one_update_call_the_last_write_wins():
    buf = added(4, alpha=0.6)
    for _ in range(2):
        np.testing.assert_array_equal(buf.sample(4).action, [0, 1, 2, 3])
    buf.update_priorities(np.array([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]], np.float32))  # (K, B)
    buf.sample(1)
    np.testing.assert_allclose(buf.tree.leaves(), (np.array([5.0, 6.0, 7.0, 8.0]) + EPS) ** 0.6, rtol=1e-12)


def test_new_transitions_get_the_largest_priority_seen():
    buf = added(3, capacity=10, alpha=0.6)
    np.testing.assert_array_equal(buf.tree.leaves()[:3], [1.0, 1.0, 1.0])  # 1 before any |TD|
    b = buf.sample(3)
    buf.update_priorities(np.array([4.0, 0.5, 2.0])[b.action])
    buf.sample(3)  # writes them
    buf.add(np.zeros(SHAPE, np.uint8), 3, 0.0, np.zeros(SHAPE, np.uint8), False)
    assert buf.tree.get([3])[0] == pytest.approx((4 + EPS) ** 0.6, rel=1e-12)
    # The max is of every priority seen, not of those in the tree now.
    buf.update_priorities(np.full(3, 0.1))
    buf.sample(4)
    buf.add(np.zeros(SHAPE, np.uint8), 4, 0.0, np.zeros(SHAPE, np.uint8), False)
    assert buf.tree.get([4])[0] == pytest.approx((4 + EPS) ** 0.6, rel=1e-12)


def test_a_drawn_transition_overwritten_before_its_priority_arrives_keeps_the_max():
    buf = added(4, alpha=1.0)
    np.testing.assert_array_equal(buf.sample(4).action, [0, 1, 2, 3])
    buf.update_priorities(np.full(4, 2.0))
    buf.add(np.zeros(SHAPE, np.uint8), 4, 0.0, np.zeros(SHAPE, np.uint8), False)  # overwrites position 0
    buf.sample(1)
    np.testing.assert_allclose(buf.tree.leaves(), [1.0, 2 + EPS, 2 + EPS, 2 + EPS], rtol=1e-12)


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("n_step", [1, 3])
def test_every_stored_transition_of_every_stream_gets_the_max(layout, n_step):
    """Two streams interleaved, n-step windows that flush up to n transitions at an episode's end:
    each ring position a record writes holds the max priority right after it."""
    buf = PrioritizedReplay(LAYOUTS[layout](200, SHAPE, 0, n_step=n_step), alpha=0.6, eps=EPS)
    r = np.random.default_rng(1)
    runs_ = [[], []]
    for stream in (0, 1):
        first, steps = episode(r, 1)
        buf.begin_episode(first, stream)
        runs_[stream] = steps
    stored = 0
    for t in range(150):
        stream = int(r.integers(2))
        if not runs_[stream]:
            first, runs_[stream] = episode(r, int(r.integers(1, 7)))
            buf.begin_episode(first, stream)
        stack, last = runs_[stream].pop(0)
        start = buf.index
        buf.record(t, 0.5, stack, last, False, stream)
        count = (buf.index - start) % buf.capacity
        stored += count
        written = (start + np.arange(count)) % buf.capacity
        np.testing.assert_allclose(buf.tree.get(written), buf.max_priority ** 0.6, rtol=1e-12)
        if t % 10 == 9 and len(buf) >= 8:
            buf.sample(8)
            buf.update_priorities(r.random(8).astype(np.float32) * 3)
    assert stored == buf.stored == len(buf) and buf.steps == 150
    assert buf.max_priority > 1  # some update raised it, and later transitions got that


def test_invalid_priorities():
    buf = added(4)
    with pytest.raises(ValueError, match="no batch was drawn"):
        buf.update_priorities(np.ones(4))
    buf.sample(4)
    with pytest.raises(ValueError, match="batch\\(es\\) of 4 transitions"):
        buf.update_priorities(np.ones(3))
    buf.update_priorities(np.array([1.0, np.nan, np.inf, 3.0]))
    buf.sample(4)  # a diverged update: the old priorities stay, the tree never holds NaN
    np.testing.assert_allclose(buf.tree.leaves(), [(1 + EPS) ** 0.6, 1.0, 1.0, (3 + EPS) ** 0.6], rtol=1e-12)
    buf.update_priorities(np.array([1.0, -1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match=">= 0"):
        buf.sample(4)
    for bad in ({"alpha": -1}, {"beta": 2}, {"beta_steps": 0}, {"eps": 0}):
        with pytest.raises(ValueError, match="invalid priority"):
            PrioritizedReplay(ReplayBuffer(4, SHAPE, 0), **bad)
    with pytest.raises(ValueError, match="batch of 5 .* holding 4"):
        added(4).sample(5)


def test_the_frame_buffer_redraws_from_the_priorities():
    """One-step episodes: the oldest transitions lose their frames. Put priority only on them and one
    kept transition j: a redraw from the priorities can only land on j (a uniform redraw would not)."""
    buf = PrioritizedReplay(FrameReplayBuffer(200, SHAPE, 0), eps=EPS)
    fed(buf, episodes=400, length=1)
    kept = buf.buffer.kept(np.arange(len(buf)))
    assert 0 < (~kept).sum() < len(buf)
    j = int(np.flatnonzero(kept)[-1])
    leaves = np.where(kept, 0.0, 1.0)
    leaves[j] = 1.0
    buf.tree.set(np.arange(len(buf)), leaves)
    for _ in range(5):
        b = buf.sample(32)
        assert (b.action == buf.buffer.action[j]).all()
        np.testing.assert_array_equal(b.weight, np.ones(32, np.float32))


# -- checkpoints and the uniform path --------------------------------------------------------


def through_disk(arrays: dict, meta: dict, tmp_path) -> tuple[dict, dict]:
    """What a checkpoint does to a state: each array an npy file (no pickles), the meta JSON."""
    out = {}
    for key, value in arrays.items():
        np.save(tmp_path / f"replay_{key}.npy", value, allow_pickle=False)
        out[key] = np.load(tmp_path / f"replay_{key}.npy", allow_pickle=False)
    return out, json.loads(json.dumps(meta))


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("saved_after", ["update_priorities", "sample"])
def test_state_round_trip_gives_the_same_samples(layout, saved_after, tmp_path):
    """Saved with |TD errors| pending (as the training loop checkpoints, after an update call), or
    with a batch drawn whose |TD errors| have not come yet."""
    def make(seed):
        return PrioritizedReplay(LAYOUTS[layout](40, SHAPE, seed, n_step=2), alpha=0.7, beta=0.5, beta_steps=100)

    a, r = fed(make(0), episodes=12, length=5), np.random.default_rng(2)
    for _ in range(3):
        a.sample(8)
        a.update_priorities(r.random(8) * 4)
    if saved_after == "sample":
        a.sample(8)
    arrays, meta = a.state()
    assert len(arrays["priority_pending_td"]) == (8 if saved_after == "update_priorities" else 0)
    assert len(arrays["priority_drawn_index"]) == (8 if saved_after == "sample" else 0)
    b = make(99)
    b.load_state(*through_disk(arrays, meta, tmp_path))
    np.testing.assert_array_equal(b.tree.nodes, a.tree.nodes)
    for buf in (a, b):  # the same future on both
        fed(buf, episodes=2, length=5, seed=7)
    for t in range(6):
        td = r.random(8) * 4
        if t or saved_after == "sample":
            a.update_priorities(td)
            b.update_priorities(td)
        x, y = a.sample(8), b.sample(8)
        for name, u, v in zip(x._fields, x, y):
            np.testing.assert_array_equal(u, v, err_msg=name)
    np.testing.assert_array_equal(b.tree.nodes, a.tree.nodes)
    assert (a.max_priority, a.steps, a.stored) == (b.max_priority, b.steps, b.stored)


def test_a_checkpoint_of_the_other_kind_is_refused():
    uniform, prioritized = fed(ReplayBuffer(40, SHAPE, 0)), fed(PrioritizedReplay(ReplayBuffer(40, SHAPE, 0)))
    with pytest.raises(ValueError, match="holds a uniform replay buffer"):
        PrioritizedReplay(ReplayBuffer(40, SHAPE, 0)).load_state(*uniform.state())
    with pytest.raises(ValueError, match="holds a prioritized replay buffer"):
        ReplayBuffer(40, SHAPE, 0).load_state(*prioritized.state())


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_the_uniform_path_draws_what_it_always_drew(layout):
    """Transition k holds action k: uniform batches are default_rng(seed).integers(0, size, B) in
    sequence, and update_priorities neither changes nor draws anything."""
    buf = fed(LAYOUTS[layout](100, SHAPE, 5), episodes=10, length=6)
    rng = np.random.default_rng(5)
    for _ in range(4):
        b = buf.sample(32)
        np.testing.assert_array_equal(b.action, rng.integers(0, 60, size=32))
        assert b.weight is None
        buf.update_priorities(np.ones(32))


def test_make_replay_wraps_only_when_asked():
    config = Config(buffer_size=64, batch_size=8)
    assert type(make_replay(config, SHAPE)) is ReplayBuffer
    assert type(make_replay(config.replace(replay="frames"), SHAPE)) is FrameReplayBuffer
    buf = make_replay(config.replace(priority="proportional", priority_alpha=0.5, priority_beta=0.3), SHAPE)
    assert isinstance(buf, PrioritizedReplay) and isinstance(buf.buffer, ReplayBuffer)
    assert (buf.alpha, buf.beta0, buf.beta_steps, buf.eps) == (0.5, 0.3, 1_000_000, 1e-6)
    prio = config.replace(priority="proportional", replay="frames")
    assert isinstance(make_replay(prio, SHAPE).buffer, FrameReplayBuffer)
    assert make_replay(prio.replace(total_steps=500), SHAPE).beta_steps == 500
    assert make_replay(prio.replace(total_steps=500, priority_beta_steps=77), SHAPE).beta_steps == 77
    assert buf.capacity == 64 and buf.nbytes > buf.buffer.nbytes and len(buf) == 0


# -- through the training program --------------------------------------------------------------


@pytest.mark.parametrize("replay,k", [("stacks", 1), ("frames", 2)])
def test_prioritized_resume_equals_one_go(tmp_path, replay, k):
    """N steps + resume + N steps = 2N steps bit for bit on the corridor. beta's horizon is given: by
    default it is the run's first --total-steps, N for the split run and 2N for the one go."""
    one, split = tmp_path / "one", tmp_path / "split"
    flags = ("--env", "corridor", "--priority", "proportional", "--priority-beta-steps", "400", "--n-step", "2",
             "--replay", replay, "--updates-per-call", str(k), "--checkpoint-every", "1000")
    assert runs.train(one, "--total-steps", "240", *flags) == 0
    assert runs.train(split, "--total-steps", "120", *flags) == 0
    assert train_main(["--resume", str(split), "--total-steps", "240", "--no-progress"]) == 0
    a, b = runs.untimed(runs.rows(one)), runs.untimed(runs.rows(split))
    assert a == b and len(a) >= 5
    assert (one / "params.msgpack").read_bytes() == (split / "params.msgpack").read_bytes()
    # The priorities did move away from the initial 1.
    latest = (split / "checkpoint" / "latest").read_text()
    manifest = json.loads((split / "checkpoint" / latest / "manifest.json").read_text())
    entry = manifest["arrays"]["replay_priority_leaves"]
    leaves = read_array(split / "checkpoint" / "chunks", "replay_priority_leaves", entry)
    assert (leaves[:240] > 0).all() and len(np.unique(leaves[:240])) > 50


def test_a_larger_budget_keeps_betas_annealing_over_the_first():
    """Config.continued: beta's horizon, when it defaults to --total-steps, stays the first budget."""
    c = Config(priority="proportional", total_steps=100)
    assert c.continued(total_steps=200).priority_beta_steps == 100
    assert c.continued(total_steps=100).priority_beta_steps is None  # a killed run resumed: nothing moves
    assert c.replace(priority_beta_steps=77).continued(total_steps=200).priority_beta_steps == 77
    assert c.replace(total_steps=None).continued(total_steps=200).priority_beta_steps == 1_000_000
    assert c.replace(priority="none").continued(total_steps=200).priority_beta_steps is None  # no beta to keep


def test_a_run_resumed_to_a_larger_budget_anneals_beta_as_it_began(tmp_path):
    """120 steps, then a resume to 240, = 240 steps in one go with beta over 120 steps: the resume
    did not stretch beta's schedule to the new budget (train.py --resume, bench.py learn)."""
    one, split = tmp_path / "one", tmp_path / "split"
    flags = ("--env", "corridor", "--priority", "proportional", "--n-step", "2", "--checkpoint-every", "1000")
    assert runs.train(one, "--total-steps", "240", "--priority-beta-steps", "120", *flags) == 0
    assert runs.train(split, "--total-steps", "120", *flags) == 0
    assert train_main(["--resume", str(split), "--total-steps", "240", "--no-progress"]) == 0
    assert runs.untimed(runs.rows(one)) == runs.untimed(runs.rows(split))
    assert (one / "params.msgpack").read_bytes() == (split / "params.msgpack").read_bytes()


@pytest.mark.parametrize("argv,names", [
    (["--priority", "bogus"], ["none", "proportional"]),
    (["--priority-alpha", "-1"], ["--priority-alpha", ">= 0"]),
    (["--priority-beta", "2"], ["--priority-beta", "[0, 1]"]),
])
def test_bad_priority_flags_exit_2(argv, names, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_main([*argv, "--env", "corridor", "--run-dir", str(tmp_path / "x")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and all(name in err for name in names), err
    assert not (tmp_path / "x").exists()


def test_the_learner_benchmark_reports_the_sampling_share_of_an_update():
    """bench.py learner's headline ratio is the largest of its four sampling shares (uniform and
    prioritized, stacks and frames), each a sampling time over an update's time."""
    from jax_mario.bench.throughput import bench_learner
    from jax_mario.learner.networks import FEATURES

    # The arithmetic of the figures, not the figures: small buffers and network, no 1,000,000-transition buffer.
    res = bench_learner(calls=2, k=2, progress=lambda m: None, big=0, capacity=2_000, features=FEATURES["small"])
    shares = [res[f"{kind}_{name}"] for kind in ("sample_share", "prioritized_share") for name in ("stacks", "frames")]
    assert res["ratio"] == max(shares) and 0 < res["ratio"] < 1
    update_ms = 1e3 / res["updates_per_s_batch32"]
    for name in ("stacks", "frames"):
        assert res[f"sample_share_{name}"] == pytest.approx(res[f"sample_ms_{name}"] / update_ms)
