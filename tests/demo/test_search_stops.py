"""Where a search stops (jax_mario.demo.search, issue 39): at the flag, or in bounded time with one line on
what it reached; and the signed x_pos it ranks states by (jax_mario.envs.mario.x_position)."""

from pathlib import Path

import numpy as np
import pytest

from jax_mario.config import Config
from jax_mario.demo import cache, search
from jax_mario.demo.cache import Demo, DemoError, demo_summary
from jax_mario.envs.mario import make_env, x_position
from jax_mario.presets import apply_preset
from jax_mario.training.build import make_demo

DATA = Path(__file__).resolve().parents[1] / "data"  # the search's cached demonstrations (1-1, 1-4)


@pytest.mark.parametrize("page, x, want", [
    (0, 40, 40),            # 1-1's start
    (12, 0x80, 12 * 256 + 128),
    (0x7F, 0xFF, 32767),    # the largest page read as it is
    (0xFF, 0xFF, -1),       # the package's 65,535
    (0x80, 0, -32768),
])
def test_x_position_reads_the_page_signed(page, x, want):
    ram = np.zeros(0x800, np.uint8)
    ram[0x6D], ram[0x86] = page, x
    assert x_position(ram) == want


def test_the_env_reads_the_emulators_page_signed_and_agrees_with_the_package_on_real_pages():
    env = make_env(1, 1)
    try:
        _, info = env.reset()
        assert info["x_pos"] == env.nes._x_position == 40
        for _ in range(30):  # run right a few pages' worth of pixels
            _, _, _, _, info = env.step(1)
        assert info["x_pos"] == env.nes._x_position > 40
        env.nes.ram[0x6D] = 0xFF  # what 4-4's maze left in the page byte
        assert env._readout()[0] == -256 + int(env.nes.ram[0x86]) and env.nes._x_position >= 65280
    finally:
        env.close()


def test_a_search_that_makes_no_progress_stops_stalled_with_the_furthest_state():
    env = make_env(1, 1)
    try:  # NOOP held for 3 steps is the only macro: Mario stands at x_pos 40 for ever
        found = search.search(env, [(0, 3)], max_depth=400, patience=5)
    finally:
        env.close()
    # Stalled at depth 5, then a state a cell from depth 6, stalled again 5 depths on; the start: none is further
    assert found == search.Found([], False, 10, 40, "stalled", 6)


def test_a_search_out_of_time_stops_after_the_depth_under_way():
    env = make_env(1, 1)
    try:
        found = search.search(env, search.macros_for("paper"), patience=None, max_seconds=0.0)
    finally:
        env.close()
    assert (found.flag, found.depth, found.stop) == (False, 1, "time") and found.furthest_x > 40


def _stalled_cache(tmp_path, world, stage, cells_from=41, widened_from=1):
    """The cache file find_demo would have left for a search of world-stage that stalled at x_pos 722 (its second
    mode from depth 41; 0: a cache of the search before it had one), its wider search from agent step 1 (None:
    a cache from before the wider search)."""
    demo = Demo(world, stage, "paper", 4, "paper", [1, 1, 3], [500, 610, 722], [1.0, 1.0, 1.0], False, 96.5,
                depth=57, stop="stalled", cells_from=cells_from, widened_from=widened_from)
    cache.write_demo(tmp_path, demo)
    return demo


def test_a_stalled_search_is_cached_with_why_and_read_back(tmp_path):
    demo = _stalled_cache(tmp_path, 4, 4)
    found, cached = cache.cached_demo(tmp_path, 4, 4)
    assert cached and found == demo
    assert demo_summary(found) == ("found no way to the flag: furthest x_pos 722 after 57 depths and 96 s "
                                   "(stalled: its furthest x_pos stopped growing, a state a cell from depth 41, "
                                   "then a beam of 64 from agent step 1)")


def test_a_cache_that_stalled_before_the_search_kept_a_state_a_cell_is_searched_again(tmp_path, monkeypatch):
    _stalled_cache(tmp_path, 4, 4, cells_from=0, widened_from=None)
    again = Demo(4, 4, "paper", 4, "paper", [1, 3], [600, 900], [1.0, 1.0], False, 50.0, depth=80, stop="stalled",
                 cells_from=33, widened_from=0)
    calls = []
    monkeypatch.setattr(cache, "find_demo", lambda *args, **kwargs: calls.append(args) or again)
    assert cache.cached_demo(tmp_path, 4, 4) == (again, False) and len(calls) == 1
    assert cache.cached_demo(tmp_path, 4, 4) == (again, True) and len(calls) == 1  # the new search is final


def test_a_cache_from_before_the_wider_search_gets_that_search_alone_from_its_kept_path(tmp_path, monkeypatch):
    old = _stalled_cache(tmp_path, 4, 4, widened_from=None)
    wider = Demo(4, 4, "paper", 4, "paper", [1, 1, 3, 0], [500, 610, 722, 730], [1.0] * 4, False, 150.0, depth=90,
                 stop="stalled", cells_from=41, widened_from=0)
    calls = []
    monkeypatch.setattr(cache, "find_demo", lambda *args, **kwargs: pytest.fail("the first search ran again"))
    monkeypatch.setattr(cache, "widen_demo", lambda demo, **kwargs: calls.append(demo) or wider)
    assert cache.cached_demo(tmp_path, 4, 4) == (wider, False) and calls == [old]
    assert cache.cached_demo(tmp_path, 4, 4) == (wider, True) and len(calls) == 1  # widened once: final


def test_training_on_a_stage_without_a_path_fails_in_one_line_naming_what_it_reached(tmp_path):
    _stalled_cache(tmp_path, 4, 4)
    config = Config(**apply_preset("demo", {"world": 4, "stage": 4}))
    with pytest.raises(DemoError) as e:
        make_demo(config, tmp_path, progress=lambda line: None)
    message = str(e.value)
    assert "\n" not in message and message.startswith("--demo search: the search of 4-4 found no way to the flag")
    assert "furthest x_pos 722" in message


class StandIn:
    """A stand-in for MarioEnv: its state is the attributes named in FIELDS, all 0 at the level start."""

    FIELDS: tuple = ()

    def reset(self):
        for name in self.FIELDS:
            setattr(self, name, 0)
        return None, self._info()

    def snapshot(self):
        return tuple(getattr(self, name) for name in self.FIELDS)

    def restore(self, state):
        for name, value in zip(self.FIELDS, state, strict=True):
            setattr(self, name, value)


class Ledge(StandIn):
    """A stand-in for MarioEnv on a line: wait (0), walk one cell (1) or jump three (2); the flag at cell 8. A jump
    that lands on cell 3 or beyond dooms Mario (he dies at his next step, whatever he does), so the furthest
    state after a jump is always the doomed one: a beam of one that keeps the furthest dies with it."""

    FIELDS = ("x", "doomed")

    def _info(self):
        return {"x_pos": 8 * self.x, "y_pos": 0, "flag_get": self.x >= 8}  # 8 px a cell: one search key a cell

    def step(self, action):
        if self.doomed:
            return None, 0.0, True, False, {**self._info(), "flag_get": False}
        self.x += (0, 1, 3)[action]
        self.doomed = action == 2 and self.x >= 3
        return None, 0.0, self.x >= 8, False, self._info()


def test_when_every_line_dies_the_search_goes_back_to_the_states_its_beam_cut():
    macros = [(0, 1), (1, 1), (2, 1)]
    found = search.search(Ledge(), macros, beam=1, patience=None)
    # Walked to cell 5 (each jump before doomed the beam's one line, and it went back to the walk), then
    # jumped to the flag: the jump that reaches the flag ends the search before its doom.
    assert (found.actions, found.flag, found.stop) == ([1, 1, 1, 1, 1, 2], True, "flag")
    without = search.search(Ledge(), macros, beam=1, patience=None, backtrack=0)
    assert without == search.Found([2], False, 2, 24, "dead end")  # the doomed jump was its furthest


def test_a_castles_end_the_axe_counts_as_the_stages_end():
    # The search's 1-4 path (bin/bench.py stages 1, 2026-12-24: 220 agent steps, 226 s niced), cached as
    # training keeps it: replayed from the stage's start, only its last step ends the stage, at the axe
    # (gym-super-mario-bros' world-over mode, Bowser in an enemy slot), not at a flagpole.
    found, cached = cache.cached_demo(DATA, 1, 4, "paper", "paper", 4)
    assert cached and found.flag and len(found) == 220 and found.stop == "flag"
    env = make_env(1, 4)
    try:
        _, _, flag = cache.replay(env, found.actions[:-1])
        assert not flag and not env.nes._flag_get
        _, _, terminated, _, info = env.step(found.actions[-1])
        assert terminated and info["flag_get"] and env.nes._is_world_over and 0x2D in env.nes._enemy_types
    finally:
        env.close()


class Loop(StandIn):
    """A stand-in for a maze (4-4's loops): two floors; walk (0) one cell, run (1) two cells on the lower floor and one
    on the upper, climb (2) to the upper floor at cell 1 only (elsewhere it waits). Crossing cell 6 on the lower floor
    loops Mario back to cell 1, a copy of the way he came; the flag at cell 10. Running on the lower floor is the
    furthest right at every depth, so a beam that keeps the furthest right cuts the upper floor's line for ever."""

    FIELDS = ("x", "floor")

    def _info(self):
        return {"x_pos": 64 * self.x, "y_pos": 32 * self.floor, "flag_get": self.x >= 10}  # two cells a CELL wide

    def step(self, action):
        before = self.x
        if action == 0:
            self.x += 1
        elif action == 1:
            self.x += 2 if self.floor == 0 else 1
        elif self.x == 1:
            self.floor = 1
        if before < 6 <= self.x and self.floor == 0:
            self.x = 1
        return None, 0.0, self.x >= 10, False, self._info()


def test_a_maze_that_loops_back_is_passed_by_a_state_a_cell_once_the_furthest_right_stalls():
    macros = [(0, 1), (1, 1), (2, 1)]
    furthest = search.search(Loop(), macros, beam=4, patience=None, max_depth=60)
    assert furthest == search.Found([1, 1, 0], False, 60, 320, "depth")  # ran to cell 5, then every line looped
    found = search.search(Loop(), macros, beam=4, patience=8, max_depth=60)
    assert found.flag and found.stop == "flag" and found.cells_from == 12  # stalled at depth 11: cells from 12
    env = Loop()
    env.reset()
    for a in found.actions:  # the path replays to the flag, over the upper floor past cell 6
        _, _, done, _, info = env.step(a)
    assert done and info["flag_get"] and env.floor == 1
    assert search.search(Loop(), macros, beam=2, patience=8, max_depth=60).stop == "stalled"  # too narrow a beam


def test_ranking_by_cells_takes_the_furthest_of_each_cell_first():
    # Lines (progress, state, path, y_pos, room, x_pos, on the ground); CELL is 128 x 32 pixels
    children = [search.Line(x, state, [], y, None, x, True) for x, state, y in
                ((300, "a", 0), (290, "b", 0), (260, "c", 64), (100, "d", 0), (50, "e", 0))]
    assert [c[1] for c in search._rank(children, False)] == ["a", "b", "c", "d", "e"]
    # cells (2, 0): a, b; (2, 2): c; (0, 0): d, e -> the first of each by their furthest x_pos, then the seconds
    assert [c[1] for c in search._rank(children, True)] == ["a", "c", "d", "b", "e"]
    # b standing and a in the air share no cell: b is kept in the first round
    b_stands = [c._replace(ground=c.state != "a") for c in children]
    assert [c[1] for c in search._rank(b_stands, True)] == ["a", "b", "c", "d", "e"]
    assert search._rank([], True) == [] == search._rank([], False)  # every line died: the backtrack's turn


class Rooms(StandIn):
    """A stand-in for a pipe and a maze's loop, both of which send x_pos back to 0: walk (0) one cell of 128 px;
    at cell 3 either action enters; with ``pipe`` Mario comes out at x_pos 0 of another room (its "area"), whose
    cell 2 is the flag, else at x_pos 0 of the same room, looped back to the way he came."""

    FIELDS = ("x", "room")

    def __init__(self, pipe: bool):
        self.pipe = pipe

    def _info(self):
        return {"x_pos": 128 * self.x, "y_pos": 0, "flag_get": self.room == 1 and self.x >= 2, "area": (self.room,)}

    def step(self, action):
        if self.x == 3 and self.room == 0:
            self.x, self.room = 0, int(self.pipe)
        else:
            self.x += 1
        info = self._info()
        return None, 0.0, info["flag_get"], False, info


def test_a_line_the_maze_loops_back_in_the_same_room_is_dropped_and_a_pipe_to_another_room_is_not():
    macros = [(0, 1), (1, 1)]
    assert search.search(Rooms(pipe=True), macros, beam=1, patience=None) == \
        search.Found([0, 0, 0, 0, 0, 0], True, 6, 256, "flag")  # through the pipe (x_pos 384 -> 0) to the flag
    # Every line at cell 3 is looped 384 px back in its room: dropped, as if Mario died there, so no line is left
    assert search.search(Rooms(pipe=False), macros, beam=1, patience=None) == \
        search.Found([0, 0, 0], False, 4, 384, "dead end")


def test_a_lines_progress_goes_on_through_a_pipe_and_a_loop_drops_it():
    parent = search.Line(3000, "s", [1], 79, (2, 37), 2656)  # 1-2 before its exit pipe, 344 px of earlier rooms
    pipe = search._child(parent, {"x_pos": 0, "y_pos": 79, "area": (1, 37)}, "t", [1, 1])
    assert (pipe.progress, pipe.x, pipe.area, pipe.path) == (3001, 0, (1, 37), [1, 1])  # a pixel ahead, x_pos anew
    after = search._child(pipe, {"x_pos": 2872, "y_pos": 79, "area": (1, 37)}, "u", [1, 1, 1])
    assert after.progress == 3001 + 2872
    assert search._child(parent, {"x_pos": 2600, "y_pos": 79, "area": (2, 37)}, "v", []).progress == 2944
    assert search._child(parent, {"x_pos": 1056, "y_pos": 79, "area": (2, 37)}, "w", []) is None  # looped back
