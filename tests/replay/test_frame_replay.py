"""The memory-lean replay buffer returns exactly the batches of the simple one."""

import numpy as np
import pytest

from jax_mario.replay.buffer import ReplayBuffer, transition_bytes
from jax_mario.replay.frames import FrameReplayBuffer, frame_transition_bytes

SHAPE = (4, 6, 6)


def episodes(seed: int, steps: int, min_len=3, max_len=12):
    """Env-like steps: (reset stack, [(action, reward, next stack, terminated, truncated), ...]) per episode."""
    r = np.random.default_rng(seed)
    out, t = [], 0
    while t < steps:
        frame = r.integers(0, 256, SHAPE[1:], dtype=np.uint8)
        stack = np.stack([frame] * SHAPE[0])
        first, length, ends_by_death = stack, int(r.integers(min_len, max_len + 1)), bool(r.random() < 0.7)
        rows = []
        for k in range(length):
            stack = np.concatenate([stack[1:], r.integers(0, 256, (1, *SHAPE[1:]), dtype=np.uint8)])
            last = k == length - 1
            rows.append((t, float(r.normal()), stack, last and ends_by_death, last and not ends_by_death))
            t += 1
        out.append((first, rows))
    return out


def feed(buffer, data):
    for first, rows in data:
        buffer.begin_episode(first)
        for row in rows:
            buffer.record(*row)
    return buffer


@pytest.mark.parametrize("n_step", [1, 3])
def test_same_batches_as_the_simple_buffer(n_step):
    data = episodes(seed=n_step, steps=170)  # wraps a 50-transition ring three times
    simple = feed(ReplayBuffer(50, SHAPE, seed=7, n_step=n_step, gamma=0.9), data)
    lean = feed(FrameReplayBuffer(50, SHAPE, seed=7, n_step=n_step, gamma=0.9), data)
    total = sum(len(rows) for _, rows in data)
    assert (len(simple), simple.index) == (len(lean), lean.index) == (50, total % 50)
    for _ in range(20):
        a, b = simple.sample(16), lean.sample(16)
        assert a.weight is None and b.weight is None  # uniform replay: no importance weights
        for name, x, y in zip(a._fields[:6], a[:6], b[:6]):  # the transitions; weight and demo are None
            np.testing.assert_array_equal(x, y, err_msg=name)
            assert x.dtype == y.dtype, name


def test_short_episodes_never_mix_frames_of_two_episodes():
    # One-step episodes need two frames a transition: more than the frame ring keeps for
    # 200 transitions, so the oldest lose their frames and must not be drawn.
    data = episodes(seed=3, steps=400, min_len=1, max_len=1)
    truth = {row[0]: (first, row[2]) for first, rows in data for row in rows}
    lean = feed(FrameReplayBuffer(200, SHAPE, seed=0), data)
    drawn = set()
    for _ in range(30):
        b = lean.sample(32)
        for action, obs, next_obs in zip(b.action, b.obs, b.next_obs):
            np.testing.assert_array_equal(obs, truth[action][0])
            np.testing.assert_array_equal(next_obs, truth[action][1])
            drawn.add(int(action))
    # 800 frames written, 276 kept: transition k needs frames 2k and 2k + 1, so k >= 262 survive
    assert lean.frames_capacity == 276 and min(drawn) >= 262
    assert max(drawn) == 399


def test_state_round_trip():
    data = episodes(seed=5, steps=90)
    lean = feed(FrameReplayBuffer(40, SHAPE, seed=1, n_step=3, gamma=0.5), data[:-1])
    first, rows = data[-1]
    lean.begin_episode(first)
    for row in rows[:2]:  # stop inside an episode, with steps in the n-step window
        lean.record(*row)
    arrays, meta = lean.state()
    copy = FrameReplayBuffer(40, SHAPE, seed=99, n_step=3, gamma=0.5)
    copy.load_state(arrays, meta)
    for buf in (lean, copy):
        for row in rows[2:]:
            buf.record(*row)
    a, b = lean.sample(20), copy.sample(20)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_memory_per_transition():
    lean, stacks = frame_transition_bytes((4, 84, 84)), transition_bytes((4, 84, 84))
    assert lean < 7_600 and stacks > 56_000
    assert 1_000_000 * lean < 8e9


def test_an_episode_that_begins_from_a_save_state():
    """A restarted episode's first stack holds four different frames: the buffer stores them as
    a chain and returns exactly the stacks the simple buffer stores whole."""
    r = np.random.default_rng(5)
    restored = r.integers(0, 256, SHAPE, dtype=np.uint8)
    data = episodes(seed=9, steps=30)
    first, rows = data[1]
    data[1] = (restored, [(a, rew, np.concatenate([restored[1:], nxt[-1:]]) if k == 0 else nxt, te, tr)
                          for k, (a, rew, nxt, te, tr) in enumerate(rows)])
    # Each later stack of that episode must continue from the restored one, frame by frame.
    stacks, fixed = restored, []
    for a, rew, nxt, te, tr in data[1][1]:
        stacks = np.concatenate([stacks[1:], nxt[-1:]])
        fixed.append((a, rew, stacks, te, tr))
    data[1] = (restored, fixed)
    lean, whole = feed(FrameReplayBuffer(100, SHAPE, seed=3), data), feed(ReplayBuffer(100, SHAPE, seed=3), data)
    for _ in range(5):
        a, b = lean.sample(16), whole.sample(16)
        for x, y in zip(a[:6], b[:6]):  # the transitions; weight and demo are None
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("n_step", [1, 3])
def test_interleaved_streams_match_the_simple_buffer(n_step):
    """Two environments feeding one buffer: their frames interleave in the ring."""
    a, b = episodes(seed=10, steps=90), episodes(seed=11, steps=90)

    def steps(data):
        for first, rows in data:
            yield ("begin", first)
            for row in rows:
                yield ("record", row)

    simple = ReplayBuffer(60, SHAPE, seed=4, n_step=n_step, gamma=0.9)
    lean = FrameReplayBuffer(60, SHAPE, seed=4, n_step=n_step, gamma=0.9)
    for pair in zip(steps(a), steps(b)):
        for stream, (kind, value) in enumerate(pair):
            for buf in (simple, lean):
                if kind == "begin":
                    buf.begin_episode(value, stream=stream)
                else:
                    buf.record(*value, stream=stream)
    assert len(simple) == len(lean) == 60
    for _ in range(20):
        for x, y in zip(simple.sample(16), lean.sample(16)):
            np.testing.assert_array_equal(x, y)
