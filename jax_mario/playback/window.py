"""Watch the agent play: the episodes' frames in a window, at the game's speed (evaluate.py --render).

The window is nes-py's own pyglet viewer, the one its ``render(mode="human")`` opens, fed the
full-resolution frames the environment keeps with ``render_mode="rgb_array"`` (every emulator
frame, so a frame skip of 4 still plays smoothly). The NES draws 60 frames a second; ``fps``
changes the pace. It has the Recorder's interface (``add``, ``close``), so evaluation plays
into a window, a file, or both.
"""

from __future__ import annotations

import os
import sys
import time

NES_FPS = 60
SCALE = 2  # 256 x 240 is small on today's screens


class NoDisplay(RuntimeError):
    """No screen to open a window on; one line naming --record instead."""


def check_display() -> None:
    """NoDisplay on Linux without $DISPLAY (pyglet would fail there with a long traceback)."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise NoDisplay("--render needs a display and $DISPLAY is unset: record the episodes instead with "
                        "--record FILE.gif (or FILE.mp4)")


class Window:
    """A window that shows frames at ``fps`` (see the module doc)."""

    def __init__(self, caption: str = "jax-mario", fps: float = NES_FPS, scale: int = SCALE):
        check_display()
        from nes_py._image_viewer import (
            ImageViewer,  # pyglet, imported only when a window is wanted
        )

        self.viewer = ImageViewer(caption, 240 * scale, 256 * scale)
        self.period = 1.0 / fps
        self._due = None  # when the next frame is to be shown

    def add(self, frames) -> None:
        for frame in frames:
            now = time.perf_counter()
            if self._due is not None and now < self._due:
                time.sleep(self._due - now)
            self.viewer.show(frame)
            self._due = max(now, self._due or now) + self.period

    def close(self) -> None:
        self.viewer.close()


class Sinks:
    """Frames to several of Recorder and Window at once."""

    def __init__(self, sinks: list):
        self.sinks = sinks

    def add(self, frames) -> None:
        for sink in self.sinks:
            sink.add(frames)

    def close(self) -> None:
        for sink in self.sinks:
            sink.close()
