"""The paper's environment, on the real emulator (sections 2.2-2.4)."""

import cv2
import jax.numpy as jnp
import numpy as np
import pytest
from gym_super_mario_bros import SuperMarioBrosEnv

from jax_mario import ACTION_SETS, make_env
from jax_mario.config import Config
from jax_mario.envs.actions import action_bytes
from jax_mario.envs.preprocessing import downsample, max_pool, paper_frame_reward
from jax_mario.training.build import num_actions

RIGHT = 1  # "Move Right" in the paper's action set
FRAMES_TO_FIRST_GOOMBA = 160  # walking right from the start of 1-1, measured once, deterministic


def luma(rgb: np.ndarray) -> np.ndarray:
    """ITU-R 601 luma in nes-py's fixed point, computed from the RGB screen."""
    rgb = rgb.astype(np.uint32)
    return ((77 * rgb[..., 0] + 150 * rgb[..., 1] + 29 * rgb[..., 2]) >> 8).astype(np.uint8)


class Oracle:
    """The definition replayed on the package's own per-frame API and its info dict."""

    def __init__(self, skip: int):
        self.nes = SuperMarioBrosEnv(target=(1, 1))
        self.skip = skip
        screen, info = self.nes.reset()
        self.x, self.t = info["x_pos"], info["time"]
        self.first = cv2.resize(luma(screen), (84, 84), interpolation=cv2.INTER_AREA)

    def step(self, byte: int):
        grays, reward, unclipped, terminated = [], 0.0, 0.0, False
        while len(grays) < self.skip and not terminated:
            screen, _, terminated, _, info = self.nes.step(byte)
            grays.append(luma(screen))
            v = info["x_pos"] - self.x
            v = 0 if abs(v) > 5 else v
            c = min(info["time"] - self.t, 0)
            d = -25 if (info["is_dying"] or info["is_dead"]) else 0
            unclipped += v + c + d
            reward += float(np.clip(v + c + d, -15, 15))
            self.x, self.t = info["x_pos"], info["time"]
        pooled = np.maximum(grays[-2], grays[-1]) if len(grays) > 1 else grays[-1]
        frame = cv2.resize(pooled, (84, 84), interpolation=cv2.INTER_AREA)
        return frame, reward, unclipped, terminated, len(grays)


# -- pure functions on synthetic inputs ------------------------------------------------


@pytest.mark.parametrize(
    "x, x_last, time, time_last, dying, expected",
    [
        (43, 40, 400, 400, False, (3.0, 3.0)),  # moving right pays dx
        (37, 40, 400, 400, False, (-3.0, -3.0)),  # moving left costs dx
        (46, 40, 400, 400, False, (0.0, 0.0)),  # |dx| > 5 is a reset or warp: 0
        (34, 40, 400, 400, False, (0.0, 0.0)),
        (45, 40, 400, 400, False, (5.0, 5.0)),  # 5 still counts
        (40, 40, 399, 400, False, (-1.0, -1.0)),  # a clock tick costs 1
        (40, 40, 400, 0, False, (0.0, 0.0)),  # the clock going up (a reset) costs nothing
        (42, 40, 399, 400, True, (-24.0, -15.0)),  # death: 2 - 1 - 25, clipped to -15
        (40, 40, 400, 400, True, (-25.0, -15.0)),
    ],
)
def test_paper_frame_reward(x, x_last, time, time_last, dying, expected):
    assert paper_frame_reward(x, x_last, time, time_last, dying) == expected


def test_max_pool_takes_the_brighter_pixel():
    older = np.array([[0, 10], [200, 7]], np.uint8)
    newer = np.array([[5, 3], [100, 7]], np.uint8)
    np.testing.assert_array_equal(max_pool(older, newer), [[5, 10], [200, 7]])


def test_downsample_keeps_constants_and_edges():
    assert (downsample(np.full((240, 256), 77, np.uint8)) == 77).all()
    img = np.zeros((240, 256), np.uint8)
    img[:120] = 255  # 240 / 84 rows per output row: the edge falls exactly between rows 41 and 42
    out = downsample(img)
    assert out.shape == (84, 84) and out.dtype == np.uint8
    assert (out[:42] == 255).all() and (out[42:] == 0).all()


def test_paper_action_bytes():
    # NOOP, right, A, right+A, right+A+B as NES controller bitmaps
    assert action_bytes("paper") == (0x00, 0x80, 0x01, 0x81, 0x83)
    assert len(action_bytes("complex")) == 12


# -- the real emulator ------------------------------------------------------------------


def test_observation_shape_dtype_range_and_reset_fill():
    env = make_env()
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    assert env.observation_space.contains(obs)
    assert all((obs[i] == obs[0]).all() for i in range(4))  # reset fills the stack
    assert 0 < obs.mean() < 255 and obs.std() > 10  # a real picture, not a blank
    assert {"x_pos", "flag_get", "time", "life", "score", "reward", "reward_unclipped"} <= set(info)
    assert info["x_pos"] == 40 and info["time"] == 400 and info["world"] == 1 and info["stage"] == 1


def test_stack_shifts_newest_last():
    env = make_env()
    prev, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(RIGHT)
        np.testing.assert_array_equal(obs[:-1], prev[1:])
        prev = obs
    assert not (obs[-1] == obs[0]).all()  # Mario moved: the frames differ


@pytest.mark.parametrize("skip", [1, 3, 4, 6])
def test_frame_skip_pooling_and_reward_match_the_definition(skip):
    """Every agent step until the first Goomba kills Mario, against the oracle.

    Death comes at emulator frame 160: with skip 3 the last step has 1 frame, with
    skip 6 it has 4, so the early stop and the pooling at the last two frames of a
    cut-short step are both exercised.
    """
    env, oracle = make_env(frame_skip=skip), Oracle(skip)
    obs, _ = env.reset()
    np.testing.assert_array_equal(obs[-1], oracle.first)
    total_frames, terminated = 0, False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(RIGHT)
        frame, r, u, t, frames = oracle.step(0x80)
        np.testing.assert_array_equal(obs[-1], frame)
        assert (reward, info["reward_unclipped"], terminated, info["frames"]) == (r, u, t, frames)
        assert not truncated
        total_frames += frames
    assert total_frames == FRAMES_TO_FIRST_GOOMBA
    assert info["is_dying"] and not info["flag_get"]
    assert info["x_pos"] == 296
    assert info["frames"] == (FRAMES_TO_FIRST_GOOMBA - 1) % skip + 1
    assert reward < 0 and info["reward_unclipped"] <= reward - 5  # v + c - 25 clipped to -15, v <= 5
    with pytest.raises(RuntimeError, match="reset"):
        env.step(RIGHT)


def test_package_reward_passes_through():
    env = make_env(reward="package")
    nes = SuperMarioBrosEnv(target=(1, 1))
    env.reset(), nes.reset()
    rng = np.random.default_rng(3)
    for a in rng.integers(5, size=60):
        _, reward, terminated, _, info = env.step(a)
        expected = 0.0
        for _ in range(info["frames"]):
            _, r, t, _, _ = nes.step(action_bytes("paper")[a])
            expected += r
        assert reward == expected and terminated == t
        if terminated:
            break


def test_same_actions_same_observations_in_fresh_envs():
    actions = np.random.default_rng(7).integers(5, size=200)

    def run():
        env = make_env()
        frames = [env.reset(seed=123)[0]]
        for a in actions:
            obs, _, terminated, _, _ = env.step(a)
            frames.append(obs)
            if terminated:
                frames.append(env.reset()[0])
        return np.stack(frames)

    a, b = run(), run()
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a.reshape(len(a), -1), axis=0)) > 100  # the run went somewhere


def test_action_types_agree():
    results = []
    for action in (RIGHT, np.int64(RIGHT), np.uint8(RIGHT), jnp.int32(RIGHT)):
        env = make_env()
        env.reset()
        for _ in range(5):
            obs, *_ = env.step(action)
        results.append(obs)
    for obs in results[1:]:
        np.testing.assert_array_equal(obs, results[0])


def test_stall_truncation():
    env = make_env(stall_steps=10)
    env.reset()
    for i in range(10):
        _, _, terminated, truncated, info = env.step(0)  # Stay Still: x never grows
        assert not terminated and truncated == (i == 9)
    with pytest.raises(RuntimeError):
        env.step(0)
    env.reset()
    _, _, _, truncated, _ = env.step(RIGHT)
    assert not truncated


@pytest.mark.parametrize("world", range(1, 9))
def test_every_world_and_stage(world):
    for stage in range(1, 5):
        env = make_env(world, stage)
        obs, info = env.reset()
        assert (info["world"], info["stage"]) == (world, stage)
        obs, *_ = env.step(RIGHT)
        assert obs.shape == (4, 84, 84)
        env.close()


def test_action_sets_and_render():
    for name, buttons in ACTION_SETS.items():
        env = make_env(actions=name)
        # num_actions reads the count off the config, as the command lines do before any emulator starts.
        assert env.action_space.n == len(buttons) == len(env.get_action_meanings()) == num_actions(Config(actions=name))
        env.close()
    assert [num_actions(Config(actions=a)) for a in ("paper", "right_only", "simple", "complex")] == [5, 5, 7, 12]
    assert num_actions(Config(env="corridor")) == 2
    env = make_env(render_mode="rgb_array")
    env.reset()
    env.step(RIGHT)
    frame = env.render()
    assert frame.shape == (240, 256, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(luma(frame), env.nes.observation("grayscale"))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"actions": "left_only"}, "'paper', 'right_only', 'simple', 'complex'"),
        ({"reward": "score"}, "'paper', 'package'"),
        ({"world": 0}, "1..8"),
        ({"world": 9}, "1..8"),
        ({"stage": 5}, "1..4"),
        ({"frame_skip": 0}, "frame_skip"),
        ({"frame_stack": 0}, "frame_stack"),
        ({"stall_steps": 0}, "stall_steps"),
        ({"render_mode": "human"}, "'rgb_array'"),
    ],
)
def test_bad_input_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_env(**kwargs)


@pytest.mark.parametrize("action", [5, -1, 1.0, "1"])
def test_bad_action_raises(action):
    env = make_env()
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(action)
