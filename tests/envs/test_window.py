"""evaluate.py --render: the episodes in a window, under a virtual X server (Xvfb, a Debian package).

Xvfb's -fbdir keeps its screen in a file (XWD format) that the test reads back: an independent
screenshot of what the window drew.
"""

import os
import shutil
import subprocess
import threading
import time

import numpy as np
import pytest

from jax_mario.cli.evaluate import evaluate_main
from jax_mario.envs.mario import make_env
from jax_mario.playback.window import SCALE, Window

XWD_FIELDS = 25  # uint32 big-endian fields of an XWD header (X11's XWDFile.h)


@pytest.fixture(scope="module")
def display(tmp_path_factory):
    """A virtual screen 640x600x24 on a display Xvfb chooses, one for the module (pyglet keeps its
    first connection to the X server); its framebuffer file."""
    tmp_path = tmp_path_factory.mktemp("xvfb")
    if shutil.which("Xvfb") is None:
        pytest.fail("the window test needs Xvfb: apt-get install xvfb (make test installs it when run as root)")
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "640x600x24", "-fbdir",
                             str(tmp_path), "-nolisten", "tcp"], pass_fds=(write,), stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    before = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = f":{number}"
    yield tmp_path / "Xvfb_screen0"
    if before is None:
        del os.environ["DISPLAY"]
    else:
        os.environ["DISPLAY"] = before
    proc.terminate()
    proc.wait()


def screenshot(path) -> np.ndarray:
    """The screen as (height, width, 3) RGB, from Xvfb's XWD framebuffer (32 bits a pixel, BGRX)."""
    data = path.read_bytes()
    fields = [int.from_bytes(data[4 * i:4 * i + 4], "big") for i in range(XWD_FIELDS)]
    header, width, height, byte_order, bits, line, ncolors = (fields[i] for i in (0, 4, 5, 7, 11, 12, 19))
    assert bits == 32 and byte_order == 0  # LSB first: B, G, R, unused
    pixels = np.frombuffer(data, np.uint8, count=line * height, offset=header + 12 * ncolors)
    return pixels.reshape(height, line // 4, 4)[:, :width, 2::-1]


def test_the_window_shows_the_games_frames(display):
    env = make_env(render_mode="rgb_array")
    env.reset()
    window = Window(fps=1000)
    try:
        for _ in range(30):
            env.step(1)
            window.add(env.frames)
        frame = env.frames[-1]
        shown = screenshot(display)[:240 * SCALE, :256 * SCALE].astype(int)
    finally:
        window.close()
        env.close()
    assert shown.std() > 20 and len(np.unique(shown.reshape(-1, 3), axis=0)) > 8  # not blank
    # The window, at the screen's top left, holds the last frame at twice its size.
    assert np.abs(shown - frame.repeat(SCALE, 0).repeat(SCALE, 1)).mean() < 12


def test_evaluate_render_plays_in_a_window(display, capsys):
    # Screenshots while it plays (the window closes at the end): the main thread must draw.
    stop, seen = threading.Event(), []

    def watch():
        while not stop.is_set():
            seen.append(float(screenshot(display).std()))
            time.sleep(0.05)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        code = evaluate_main(["--random", "--episodes", "1", "--render", "--fps", "600", "--stall-steps", "20",
                              "--json"])
    finally:
        stop.set()
        watcher.join()
    assert code == 0 and '"win_rate"' in capsys.readouterr().out
    assert seen[0] == 0 and max(seen) > 20  # a blank screen, then the game drawn while it played


def test_render_without_a_display_names_record_instead(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    assert evaluate_main(["--random", "--episodes", "1", "--render"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "$DISPLAY is unset" in err and "--record FILE.gif" in err


def test_bad_fps_exits_2(capsys):
    with pytest.raises(SystemExit) as e:
        evaluate_main(["--random", "--render", "--fps", "0"])
    assert e.value.code == 2 and "invalid --fps 0.0: must be > 0" in capsys.readouterr().err
