"""The castle mazes' checks, as the game makes them: at which pages SMB loops Mario back, and at which height he passes.

4-4, 7-4 and 8-4 are mazes. When the game's area parser (CurrentPageLoc, about a screen ahead of Mario) enters one
of a few pages, ProcLoopCommand checks that Mario stands (Player_State 0) at exactly one height (Player_Y_Position)
and otherwise sends him four pages back; in world 7 three checks in a row must all pass, counted in
MultiLoopCorrectCntr and MultiLoopPassCntr, and the third loops him if one did not. The pages and heights are the
ROM's tables LoopCmdWorldNumber, LoopCmdPageNumber and LoopCmdYPosition (tested against the ROM's bytes). By x_pos
alone a line that will pass looks like one that will loop (4-4's search stalled at x_pos 2,084 on the middle
floor, where the page-9 check wants the lowest corridor). So the search ranks a line by where the game will put
it: once the parser is on the page before a check, one not standing at its height as if already sent back
(:data:`BEHIND`), and in world 7 one that failed a part of the three is dropped, since the third will loop it.
Only on that page: ranked by height from the check before on, the beam's first lines were those standing in 4-4's
lowest corridor before its lava, and waited there for 150 agent steps. Go-Explore's domain-knowledge cells read the
game's RAM for the same reason (Ecoffet et al. 2021: the room and the keys of Montezuma's Revenge). 4-4's lowest
corridor is entered walking left, which the paper's five actions cannot: with them 4-4 has no path (docs/stages.md).
"""

from __future__ import annotations

from typing import NamedTuple

# The ROM's three tables, one check a column: the world (0-based: 4-4, 7-4, 8-4), the page, the height wanted.
LOOP_WORLDS = (3, 3, 6, 6, 6, 6, 6, 6, 7, 7, 7)
LOOP_PAGES = (5, 9, 4, 5, 6, 8, 9, 10, 6, 11, 16)
LOOP_HEIGHTS = (0x40, 0xB0, 0xB0, 0x80, 0x40, 0x40, 0x80, 0x40, 0xF0, 0xF0, 0xF0)  # 8-4's 0xF0: no stand passes
MAZE_STAGE = 4  # only the castles hold the loop command (the tables are keyed by world alone)
THREE_PARTS = 7  # the world (1-based) whose checks come three in a row, passed only all together
BEHIND = 1024  # pixels of progress: the four pages a loop sends Mario back


class Maze(NamedTuple):
    """What SMB's loop check reads (MarioEnv's info ``loop``): the area parser's page, Mario's height, whether he
    stands, and world 7's count of checks passed through and of those passed right."""

    page: int
    height: int
    standing: bool
    parts: int = 0
    right: int = 0


def read(info: dict) -> Maze | None:
    """The :class:`Maze` in MarioEnv's info ``loop`` (page, height, Player_State, parts, right), or None without it."""
    loop = info.get("loop")
    return None if loop is None else Maze(loop[0], loop[1], loop[2] == 0, loop[3], loop[4])


def checks(world: int, stage: int) -> list[tuple[int, int]]:
    """The (page, height) of every loop check of world-stage (1-based), in page order; [] outside the mazes."""
    if stage != MAZE_STAGE:
        return []
    return [(p, h) for w, p, h in zip(LOOP_WORLDS, LOOP_PAGES, LOOP_HEIGHTS) if w == world - 1]


def next_check(world: int, stage: int, page: int) -> tuple[int, int] | None:
    """The first check on a page after the parser's ``page`` (one on its own page has fired), or None."""
    return next((c for c in checks(world, stage) if c[0] > page), None)


def behind(world: int, stage: int, maze: Maze | None) -> int | None:
    """How far behind its progress the search ranks a line (:data:`BEHIND` where the parser is on the page before a
    check and Mario does not stand at its height, else 0), or None for a line bound to loop (world 7: a part of
    the three failed)."""
    if maze is None:
        return 0
    if world == THREE_PARTS and stage == MAZE_STAGE and maze.parts > maze.right:
        return None
    check = next_check(world, stage, maze.page)
    if check is None or check[0] != maze.page + 1 or (maze.standing and maze.height == check[1]):
        return 0
    return BEHIND
