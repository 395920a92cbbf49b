"""The paper's Super Mario Bros environment (Grebenisan et al. 2019, sections 2.1-2.4).

One agent step repeats the chosen action for ``frame_skip`` emulator frames, sums
the per-frame rewards and stops at the frame that ends the episode. The
observation is the pixel-wise max of the last two frames of that step, in
grayscale, resized to 84x84, stacked with the three observations before it:
a (4, 84, 84) uint8 array, channel first, newest frame last.

The paper's reward (section 2.3) is rebuilt from the emulator's RAM on every
frame, the same values gym-super-mario-bros reports in ``info``, so it does not
depend on the package's reward, which changed in gym-super-mario-bros 9.

Speed: the emulator costs about 1-2 ms a frame, so the loop avoids the known
slow paths: the package builds a 40-key ``info`` every frame, Gymnasium's
``GrayscaleObservation`` computes in float64, and the RGB screen is a strided
view. We advance the emulator directly, read five RAM values a frame, take
nes-py's native grayscale copy and let cv2 resize.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gym_super_mario_bros import SuperMarioBrosEnv

from jax_mario.config import REWARDS, STAGES, WORLDS
from jax_mario.envs.actions import ACTION_SETS, action_bytes
from jax_mario.envs.preprocessing import (
    FRAME_SIZE,
    downsample,
    max_pool,
    paper_frame_reward,
)

# gym-super-mario-bros' Python-side reward trackers, which the emulator's save states do not hold.
PACKAGE_TRACKERS = ("_time_last", "_x_position_max", "_score_last", "_coins_last", "_status_last",
                    "_completion_rewarded")


@dataclass(frozen=True)
class Snapshot:
    """A save state of the whole pipeline between two agent steps: the emulator's native state
    (opaque, valid in this process only), the frame stack, and the trackers the next rewards,
    infos and stall truncation depend on. :meth:`MarioEnv.restore` continues from it exactly."""

    native: object
    stack: np.ndarray
    x: int
    time: int
    x_max: int
    stall: int
    trackers: tuple
    last_byte: int = 0  # the buttons of the last frame, which sticky actions repeat


# AreaType, AreaPointer and the entrance page and control bytes of SMB's RAM: the room Mario is in. A pipe or a
# warp changes them; a castle maze's loop (the game's loop command, 4-4, 7-4, 8-4) sends him back in the same room.
AREA = (0x074E, 0x0750, 0x0751, 0x0752)
# CurrentPageLoc, Player_Y_Position, Player_State, MultiLoopPassCntr, MultiLoopCorrectCntr: what a castle maze's
# loop check reads (jax_mario.demo.mazes).
LOOP = (0x0725, 0x00CE, 0x001D, 0x06DA, 0x06D9)


def x_position(ram) -> int:
    """Mario's level x: the page byte (0x6D) times 256 plus the x on the page (0x86), as gym-super-mario-bros
    reads it, but the page read as signed: in 4-4 the package's unsigned read gave the search x_pos 65,535
    (page 0xFF), the furthest of all by 62,000, and a jump as large to the reward. No stage is 128 pages
    long, so wherever the page is a real one the two readings agree."""
    page = int(ram[0x6D])
    return (page - 256 if page >= 0x80 else page) * 256 + int(ram[0x86])


def _check_choice(name: str, value, choices) -> None:
    if value not in choices:
        valid = f"{choices[0]}..{choices[-1]}" if isinstance(choices[0], int) else ", ".join(map(repr, choices))
        raise ValueError(f"invalid {name} {value!r}: valid choices are {valid}")


def _check_positive(name: str, value) -> None:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
        raise ValueError(f"invalid {name} {value!r}: must be an integer >= 1")


class MarioEnv(gym.Env):
    """Super Mario Bros as the paper plays it; build it with :func:`make_env`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 60}

    def __init__(
        self,
        world: int = 1,
        stage: int = 1,
        actions: str = "paper",
        reward: str = "paper",
        frame_skip: int = 4,
        frame_stack: int = 4,
        stall_steps: int | None = None,
        render_mode: str | None = None,
        sticky: float = 0.0,
    ):
        _check_choice("world", world, WORLDS)
        _check_choice("stage", stage, STAGES)
        _check_choice("action set", actions, tuple(ACTION_SETS))
        _check_choice("reward", reward, REWARDS)
        _check_positive("frame_skip", frame_skip)
        _check_positive("frame_stack", frame_stack)
        if stall_steps is not None:
            _check_positive("stall_steps", stall_steps)
        _check_choice("render_mode", render_mode, (None, "rgb_array"))
        if not 0 <= sticky < 1:
            raise ValueError(f"invalid sticky {sticky!r}: the probability must be in [0, 1)")

        self.world, self.stage = world, stage
        self.action_set, self.reward_kind = actions, reward
        self.frame_skip, self.frame_stack = frame_skip, frame_stack
        self.stall_steps = stall_steps
        self.render_mode = render_mode
        self.controller_bytes = action_bytes(actions)
        self.action_space = gym.spaces.Discrete(len(self.controller_bytes))
        self.observation_space = gym.spaces.Box(
            0, 255, (frame_stack, FRAME_SIZE, FRAME_SIZE), np.uint8
        )
        self.nes = SuperMarioBrosEnv(target=(world, stage))
        # Two full-size grayscale buffers: the previous and the current frame of a skip.
        self._gray = np.empty((2, 240, 256), np.uint8)
        # With render_mode "rgb_array": every emulator frame of the last step (or the reset), full size.
        self.frames: list[np.ndarray] = []
        self._stack = np.zeros(self.observation_space.shape, np.uint8)
        self._done = True
        # Sticky actions (Machado et al. 2018): each frame, with probability ``sticky``, the previous
        # frame's buttons repeat. Their draws are seeded by reset(seed=...).
        self.sticky, self._sticky_rng, self._last_byte = float(sticky), np.random.default_rng(0), 0

    # -- emulator access -------------------------------------------------------------

    def _readout(self) -> tuple[int, int, bool, bool]:
        """x_pos (:func:`x_position`), clock, dying-or-dead and flag of the current frame, as the package's
        info has them."""
        nes = self.nes
        return x_position(nes.ram), nes._time, nes._is_dying or nes._is_dead, nes._flag_get

    def _advance(self, byte: int) -> tuple[float, float, bool]:
        """One emulator frame: (unclipped reward, clipped reward, terminated)."""
        if self.reward_kind == "package":
            _, clipped, terminated, _, info = self.nes.step(byte)
            self._x, self._time, _, _ = self._readout()
            return info["reward_total_unclipped"], clipped, terminated
        # The paper's reward: the same frame advance and end-of-episode rule as
        # NESEnv.step, without the package's per-frame reward and info.
        self.nes._frame_advance(byte)
        x, time, dying, flag = self._readout()
        unclipped, clipped = paper_frame_reward(x, self._x, time, self._time, dying)
        self._x, self._time = x, time
        return unclipped, clipped, dying or flag

    def _push(self, gray: np.ndarray) -> np.ndarray:
        """Shift the frame stack by one, newest frame last, and return a copy of it."""
        self._stack[:-1] = self._stack[1:]
        downsample(gray, out=self._stack[-1])
        return self._stack.copy()

    def _info(self, reward: float, unclipped: float, frames: int) -> dict:
        nes = self.nes
        return {
            "x_pos": self._x,
            "x_pos_max": self._x_max,
            "y_pos": nes._y_position,
            "on_ground": int(nes.ram[0x001D]) == 0,  # Player_State: 0 on the ground, 1 jumping, 2 falling, 3 climbing
            "time": self._time,
            "flag_get": nes._flag_get,
            "life": nes._life,
            "score": nes._score,
            "coins": nes._coins,
            "status": nes._player_status,
            "is_dying": nes._is_dying,
            "is_dead": nes._is_dead,
            "world": nes._world,
            "stage": nes._stage,
            "area": tuple(int(nes.ram[a]) for a in AREA),
            "loop": tuple(int(nes.ram[a]) for a in LOOP),
            "reward": reward,
            "reward_unclipped": unclipped,
            "frames": frames,
        }

    # -- Gymnasium API -----------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Restart the stage; the stack is filled with copies of the first frame."""
        super().reset(seed=seed)
        self.nes.reset(seed=seed)
        if seed is not None:
            self._sticky_rng = np.random.default_rng(seed)
        self._last_byte = 0
        self._x, self._time, _, _ = self._readout()
        self._x_max, self._stall = self._x, 0
        self.nes.observation("grayscale", output=self._gray[1])
        self._stack[:] = downsample(self._gray[1])
        self._done = False
        if self.render_mode == "rgb_array":
            self.frames = [self.nes.observation("rgb_array_contiguous")]
        return self._stack.copy(), self._info(0.0, 0.0, 0)

    def snapshot(self) -> Snapshot:
        """Save the state between agent steps (nes-py's ``dump_state``, about 30 us, plus the stack)."""
        if self._done:
            raise RuntimeError("snapshot() of a finished episode: there is no state to continue from")
        trackers = tuple(getattr(self.nes, name) for name in PACKAGE_TRACKERS)
        return Snapshot(self.nes.dump_state(), self._stack.copy(), self._x, self._time, self._x_max, self._stall,
                        trackers, self._last_byte)

    def restore(self, snapshot: Snapshot):
        """Continue from ``snapshot`` (of this or another MarioEnv of the same level in this process).

        Returns ``(obs, info)`` as :meth:`reset` does. The steps that follow produce the
        frames, rewards and infos the original episode produced from that state; the first
        pays x progress from the snapshot's x_pos, not from the level start.
        """
        self.nes.load_state(snapshot.native)
        for name, value in zip(PACKAGE_TRACKERS, snapshot.trackers):
            setattr(self.nes, name, value)
        self._stack[:] = snapshot.stack
        self._x, self._time, self._x_max, self._stall = snapshot.x, snapshot.time, snapshot.x_max, snapshot.stall
        self._last_byte, self._done = snapshot.last_byte, False
        if self.render_mode == "rgb_array":
            self.frames = [self.nes.observation("rgb_array_contiguous")]
        return self._stack.copy(), self._info(0.0, 0.0, 0)

    def step(self, action, delay: int = 0):
        """Repeat ``action`` for ``frame_skip`` frames; return the Gymnasium 5-tuple. With ``delay``
        (sticky training at the frame, jax_mario.envs.sticky), its first ``delay`` frames repeat the
        previous frame's buttons instead."""
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        try:
            index = operator.index(action)
        except TypeError:
            raise ValueError(f"invalid action {action!r}: must be an integer") from None
        if not 0 <= index < len(self.controller_bytes):
            raise ValueError(
                f"invalid action {index} for the {self.action_set!r} action set: "
                f"valid actions are 0..{len(self.controller_bytes) - 1}"
            )
        if not 0 <= delay <= self.frame_skip:
            raise ValueError(f"invalid delay {delay!r}: valid delays are 0..{self.frame_skip} frames")
        byte = self.controller_bytes[index]
        self.frames = []
        reward = unclipped = 0.0
        terminated = False
        frames = 0
        while frames < self.frame_skip and not terminated:
            repeat = bool(self.sticky) and self._sticky_rng.random() < self.sticky  # a draw every frame when sticky
            pressed = self._last_byte if repeat or frames < delay else byte
            self._last_byte = pressed
            u, r, terminated = self._advance(pressed)
            unclipped += u
            reward += r
            frames += 1
            # The step may end at any frame and the last two frames are pooled, so
            # every frame is copied, alternating between the two buffers.
            self.nes.observation("grayscale", output=self._gray[frames % 2])
            if self.render_mode == "rgb_array":
                self.frames.append(self.nes.observation("rgb_array_contiguous"))
        newest = self._gray[frames % 2]
        frame = max_pool(self._gray[(frames - 1) % 2], newest) if frames > 1 else newest
        obs = self._push(frame)

        if self._x > self._x_max:
            self._x_max, self._stall = self._x, 0
        else:
            self._stall += 1
        truncated = (
            not terminated and self.stall_steps is not None and self._stall >= self.stall_steps
        )
        self._done = terminated or truncated
        return obs, reward, terminated, truncated, self._info(reward, unclipped, frames)

    def render(self):
        """The current screen at the emulator's full resolution, (240, 256, 3) RGB uint8.

        Every frame of the last step, not only the newest, is in ``env.frames``.
        """
        if self.render_mode == "rgb_array":
            return self.frames[-1] if self.frames else self.nes.observation("rgb_array_contiguous")
        return None

    def close(self):
        if self.nes._env is not None:
            self.nes.close()

    def get_action_meanings(self) -> list[str]:
        return [" ".join(buttons) for buttons in ACTION_SETS[self.action_set]]


def make_env(
    world: int = 1,
    stage: int = 1,
    actions: str = "paper",
    reward: str = "paper",
    frame_skip: int = 4,
    frame_stack: int = 4,
    stall_steps: int | None = None,
    render_mode: str | None = None,
    sticky: float = 0.0,
) -> MarioEnv:
    """Super Mario Bros world-stage as the paper defines it (sections 2.1-2.4).

    Args:
        world, stage: the level, 1-8 and 1-4; the episode ends at the first death or the flag.
        actions: ``"paper"`` (Stay Still, Move Right, Jump, Jump Right, High Jump) or one
            of gym-super-mario-bros' ``"right_only"``, ``"simple"``, ``"complex"``.
        reward: ``"paper"`` (section 2.3, rebuilt per frame) or ``"package"``
            (gym-super-mario-bros 9's own reward, passed through).
        frame_skip: emulator frames per agent step; the observation max-pools the last two.
        frame_stack: observations stacked into one state, newest last.
        stall_steps: truncate the episode when x_pos has not passed its maximum for this
            many agent steps; ``None`` (the paper) never truncates.
        render_mode: ``"rgb_array"`` to let :meth:`MarioEnv.render` return full-size frames
            and keep every emulator frame of the last step in ``env.frames`` (for recordings).
        sticky: sticky actions (Machado et al. 2018), for evaluation: at every emulator frame,
            with this probability, the previous frame's buttons repeat instead of the action's
            (their draws seeded by ``reset(seed=...)``); 0.25 is their protocol, 0 the paper's.
    """
    return MarioEnv(world, stage, actions, reward, frame_skip, frame_stack, stall_steps, render_mode, sticky)
