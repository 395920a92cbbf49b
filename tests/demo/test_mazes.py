"""The castle mazes' loop checks (jax_mario.demo.mazes, issue 39): the ROM's tables, the ranks they give a line of
the search, and the real emulator looping Mario where the tables say."""

import json
from pathlib import Path

import gym_super_mario_bros
import pytest

from jax_mario.demo import mazes, search
from jax_mario.demo.mazes import BEHIND, Maze
from jax_mario.envs.mario import make_env

DATA = Path(__file__).resolve().parents[1] / "data"


def test_the_tables_are_the_roms_own():
    rom = (Path(gym_super_mario_bros.__file__).parent / "_roms" / "super-mario-bros.nes").read_bytes()
    at = rom.find(bytes(mazes.LOOP_WORLDS))
    assert at > 0 and rom.count(bytes(mazes.LOOP_WORLDS)) == 1  # LoopCmdWorldNumber, then the page and Y tables
    n = len(mazes.LOOP_WORLDS)
    assert rom[at + n:at + 2 * n] == bytes(mazes.LOOP_PAGES)
    assert rom[at + 2 * n:at + 3 * n] == bytes(mazes.LOOP_HEIGHTS)


def test_the_checks_of_each_maze_and_none_elsewhere():
    assert mazes.checks(4, 4) == [(5, 0x40), (9, 0xB0)]
    assert mazes.checks(7, 4) == [(4, 0xB0), (5, 0x80), (6, 0x40), (8, 0x40), (9, 0x80), (10, 0x40)]
    assert mazes.checks(8, 4) == [(6, 0xF0), (11, 0xF0), (16, 0xF0)]
    assert mazes.checks(4, 1) == [] and mazes.checks(1, 4) == [] and mazes.checks(None, None) == []
    assert mazes.next_check(4, 4, 1) == (5, 0x40)
    assert mazes.next_check(4, 4, 5) == (9, 0xB0)  # page 5's check fired when the parser entered it
    assert mazes.next_check(4, 4, 9) is None


@pytest.mark.parametrize("world, stage, maze, want", [
    (4, 4, Maze(8, 0xB0, True), 0),         # standing in 4-4's lowest corridor before the page-9 check
    (4, 4, Maze(8, 0x80, True), BEHIND),    # on the middle floor: the game will send him back
    (4, 4, Maze(8, 0xB0, False), BEHIND),   # at the height but in the air: the check wants him standing
    (4, 4, Maze(9, 0x80, True), 0),         # past the last check
    (4, 4, Maze(7, 0x80, True), 0),         # two pages before it: he may still go down
    (4, 4, Maze(4, 0x80, True), BEHIND),    # the page before page 5's check, which wants him high (0x40)
    (1, 1, Maze(8, 0x80, True), 0),         # no maze
    (7, 4, Maze(4, 0x80, True, 1, 1), 0),   # 7-4: the first part right (page 4), standing right for page 5
    (7, 4, Maze(5, 0x80, True, 1, 0), None),  # the first part wrong: the third check will loop him
    (4, 4, None, 0),                        # an environment without the loop bytes
])
def test_how_far_behind_a_line_ranks(world, stage, maze, want):
    assert mazes.behind(world, stage, maze) == want


def test_the_search_ranks_a_line_that_will_loop_behind_and_drops_a_doomed_one():
    parent = search.Line(2000, "s", [], 127, (1, 2), 2000)
    info = {"x_pos": 2012, "y_pos": 127, "area": (1, 2), "world": 4, "stage": 4, "on_ground": True}
    high = search._child(parent, {**info, "loop": (8, 0x80, 0, 0, 0)}, "t", [4])
    low = search._child(parent, {**info, "x_pos": 1990, "y_pos": 79, "loop": (8, 0xB0, 0, 0, 0)}, "u", [4])
    assert (high.progress, high.behind) == (2012, BEHIND) and (low.progress, low.behind) == (1990, 0)
    assert search._rank([high, low], cells=False) == [low, high]  # 22 px behind, but the one that will pass
    seven = {**info, "world": 7, "loop": (5, 0x80, 0, 1, 0)}
    assert search._child(parent, seven, "v", [4]) is None


def test_the_emulator_loops_mario_where_the_tables_say():
    """4-4's first search stalled on the middle floor: replayed, Mario stands at Y 0x80 with the parser on page 8,
    ranked behind; the step that takes the parser into page 9 sends him four pages back."""
    actions = json.loads((DATA / "demo-4-4-stalled.json").read_text())["actions"]
    env = make_env(4, 4)
    try:
        env.reset()
        for a in actions[:239]:
            _, _, _, _, info = env.step(int(a))
        page, height, state = info["loop"][:3]
        assert (page, height, state, info["x_pos"]) == (8, 0x80, 0, 2072)
        assert mazes.behind(4, 4, Maze(page, height, state == 0)) == BEHIND
        _, _, _, _, info = env.step(4)  # the parser enters page 9: the check fires
        assert info["loop"][0] == 9 and info["x_pos"] == 2084
        _, _, _, _, info = env.step(4)
        assert info["x_pos"] == 1072 and info["loop"][0] == 5  # looped back four pages
    finally:
        env.close()
