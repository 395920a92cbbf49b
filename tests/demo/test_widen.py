"""The wider search from where a failed search's furthest line last stood (jax_mario.demo.widen, issue 39), and
find_demo's use of it (jax_mario.demo.cache)."""

import json
from pathlib import Path

import pytest

from jax_mario.demo import cache, widen
from jax_mario.demo.search import Found, macros_for
from jax_mario.envs.mario import make_env

DATA = Path(__file__).resolve().parents[1] / "data"  # the search's cached 1-1 demonstration


@pytest.mark.parametrize("standing, back, window, want", [
    ([True, False, True, True, False, True], 0, 3, [4, 6]),  # every stand in the last 3 steps (3-5)
    ([True, False, True, True, False, True], 2, 3, [3, 4]),  # the 3 steps that end 2 before the end (1-3)
    ([True, False, True, False, False, False], 0, 3, [3]),   # no stand in the window: the last one before it
    ([False] * 6, 0, 3, [0]),                                # he stood nowhere: the level start
    ([True, True], 5, 3, [0]),                               # a window before the path's start
    ([], 0, 3, [0]),
])
def test_the_restarts_are_every_stand_of_a_window_back_steps_before_the_end(standing, back, window, want):
    assert widen.restart_steps(standing, back, window) == want


def _first_steps(n):
    return json.loads((DATA / "demo-1-1-paper-skip4-paper.json").read_text())["actions"][:n]


def test_the_wider_search_begins_with_the_path_up_to_its_restart_on_the_emulator():
    actions = _first_steps(60)  # 1-1's demonstration: Mario runs and jumps past the first Goomba
    env = make_env(1, 1)
    try:
        standing = widen.standing_after(env, actions)
        found, kept = widen.widen(env, macros_for("paper"), actions, max_depth=2, beam=3, backs=(10,), window=1)
    finally:
        env.close()
    assert len(standing) == 60 and any(standing) and not all(standing)  # he jumps from the first step, lands, jumps
    assert [kept] == widen.restart_steps(standing, 10, 1) and 0 < kept <= 50 and standing[kept - 1]
    assert found.actions[:kept] == actions[:kept] and len(found.actions) > kept  # two depths after the restart
    assert (found.depth, found.stop, found.flag) == (2, "depth", False)


class _Path:
    """A stand-in for MarioEnv along a path: Mario stands after the steps in STANDING."""

    STANDING = {1, 4, 9}

    def reset(self):
        self.t = 0
        return None, {}

    def step(self, action):
        self.t += 1
        return None, 0.0, False, False, {"on_ground": self.t - 1 in self.STANDING}


def test_the_restarts_go_back_in_turn_the_latest_stand_first_until_one_reaches_the_flag(monkeypatch):
    starts, flag_after = [], [5]  # the restart (prefix length) whose search reaches the flag

    def search(envs, macros, max_depth, beam, start, patience, max_seconds, **kwargs):
        starts.append(len(start))
        flag = len(start) == flag_after[0]
        return Found(start + [0], flag, 3, 100 + len(start), "flag" if flag else "stalled")

    monkeypatch.setattr(widen, "search", search)
    actions = list(range(12))  # he stands after steps 1, 4 and 9 of 12
    # back 0: no stand in steps 10-11, so the last before, after step 9; back 1: the same, skipped; back 3: after
    # step 4, the flag, so back 6 is not tried
    found, kept = widen.widen(_Path(), [(0, 1)], actions, backs=(0, 1, 3, 6), window=2)
    assert starts == [10, 5] and kept == 5
    assert found == Found(actions[:5] + [0], True, 6, 105, "flag")  # the flag's search, with both searches' depths

    starts.clear()  # one window over the whole path: its three stands, the latest first, two at most; no flag
    flag_after[0] = 2
    found, kept = widen.widen(_Path(), [(0, 1)], actions, backs=(0,), window=12, restarts=2)
    assert starts == [10, 5] and kept == 10 and found.furthest_x == 110 and found.depth == 6

    starts.clear()  # no time left after the first
    found, kept = widen.widen(_Path(), [(0, 1)], actions, backs=(0,), window=12, max_seconds=0.0)
    assert starts == [10] and kept == 10


def test_find_demo_searches_wider_after_a_stall_and_keeps_the_path_that_reached_the_flag(monkeypatch):
    """The wider search's result, with the depths and seconds of both searches; the first search's path when the
    wider one got no further."""
    first = Found([1, 1, 1], False, 57, 100, "stalled", 41)
    calls = []

    def wider(envs, macros, actions, max_depth, **kwargs):
        calls.append(actions)
        return Found([1, 1, 3, 3], True, 9, 140, "flag"), 2

    monkeypatch.setattr(cache, "search", lambda *args, **kwargs: first)
    monkeypatch.setattr(cache, "widen", wider)
    demo = cache.find_demo(1, 1, max_seconds=60)
    assert calls == [[1, 1, 1]]  # from the first search's furthest path
    assert (demo.actions, demo.depth, demo.stop) == ([1, 1, 3, 3], 66, "flag")
    assert (demo.widened_from, demo.cells_from) == (2, 41)
    assert len(demo.x_pos) == 4 and demo.x_pos[-1] > demo.x_pos[0] and not demo.flag  # replayed on 1-1 itself

    monkeypatch.setattr(cache, "widen", lambda *args, **kwargs: (Found([1], False, 5, 41, "stalled"), 0))  # not past
    demo = cache.find_demo(1, 1, max_seconds=60)
    assert (demo.actions, demo.depth, demo.stop, demo.widened_from) == ([1, 1, 1], 62, "stalled", 0)


@pytest.mark.parametrize("stop", ["flag", "time", "depth"])
def test_find_demo_does_not_search_wider_after_the_flag_or_a_limit(monkeypatch, stop):
    monkeypatch.setattr(cache, "search", lambda *args, **kwargs: Found([1, 1], False, 400, 80, stop))
    monkeypatch.setattr(cache, "widen", lambda *args, **kwargs: pytest.fail("searched wider"))
    demo = cache.find_demo(1, 1, max_seconds=60)
    assert (demo.stop, demo.widened_from) == (stop, None)
