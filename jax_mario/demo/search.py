"""The demonstration: a path from the level start to the flag, found by search, not by a player.

Go-Explore's first phase (Ecoffet et al. 2019, 2021) explores a deterministic emulator with
save states until a path exists; its second phase robustifies that path into a policy. Here
the first phase is a beam search over macro-actions (an action held for a few agent steps):
at each depth every kept state tries every macro, states where Mario died are dropped, the
rest are deduplicated by position and the ``beam`` furthest right are kept (once that stalls, as
in a maze whose wrong turns loop back, the furthest of as many different cells as the beam holds,
Go-Explore's cells of position). The search runs
on the training run's own environment (action set, frame skip, reward), through its save
states (``MarioEnv.snapshot``), so the path it returns is a list of the run's agent actions
that replays exactly from the level start. The level strip of the death map
(jax_mario.analysis.levelmap) is drawn along the same search. What a search found becomes a
demonstration, kept per stage, in jax_mario.demo.cache; a wider beam from where the furthest line last
stood, the search's last try on a stage, is jax_mario.demo.widen.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

from jax_mario.demo import mazes
from jax_mario.envs.actions import ACTION_SETS

# (buttons, agent steps held): wait, run, walk, run-jumps of three heights, a walking jump, then a walk left and a
# hold of down. A set without one of these buttons combinations (the paper's has no right+B, no left, no down)
# searches without that macro: 4-4's lowest corridor is entered walking left, 8-4's pipes with down.
MACROS = ((("NOOP",), 3), (("right", "B"), 2), (("right",), 2), (("right", "A", "B"), 2),
          (("right", "A", "B"), 5), (("right", "A", "B"), 9), (("right", "A"), 6), (("left",), 2), (("down",), 4))
BEAM = 24  # states kept at each depth of the search
BACKTRACK = 20  # depths whose states below the beam's cut are kept, to go back to when every line dies
LOOPED = 256  # x_pos pixels back within one macro, in the same room (MarioEnv's info "area"): a maze's loop
CELL = (128, 32)  # x_pos and y_pos pixels a cell, in the search's second mode (half a screen wide, two blocks high)


def macros_for(action_set: str) -> list[tuple[int, int]]:
    """:data:`MACROS` as (action index, steps held) of ``action_set``, those whose buttons it has."""
    index = {frozenset(buttons): i for i, buttons in enumerate(ACTION_SETS[action_set])}
    return [(index[frozenset(buttons)], hold) for buttons, hold in MACROS if frozenset(buttons) in index]


def _play(env, snapshot, macro) -> tuple[dict | None, object, int]:
    """Play one macro from ``snapshot``: the last info (None if Mario died), the new state (None at
    the flag) and the agent steps played (fewer than held when the flag came first)."""
    env.restore(snapshot)
    action, hold = macro
    for t in range(hold):
        _, _, terminated, truncated, info = env.step(action)
        if info["flag_get"]:
            return info, None, t + 1
        if terminated or truncated:
            return None, None, t + 1
    return info, env.snapshot(), hold


def _expand(env, states: list, macros: list[tuple[int, int]]) -> list[list]:
    """Every macro from every state, on one environment: for each state, each macro's ``_play``."""
    return [[_play(env, line[1], macro) for macro in macros] for line in states]


def _rank(children: list, cells: bool) -> list:
    """The children (:class:`Line`) in the beam's order: furthest progress first; with ``cells``, the furthest of
    each cell (:data:`CELL`, of progress and y_pos) first, the cells by their furthest progress, then the second of
    each, and so on, so that a beam cut keeps lines at other heights, further back and standing (Mario waiting
    at a gap's edge for a lift shares no cell with the lines that jumped off it) (a maze's loop sends every line
    at the wrong height back to a copy of the way it came; Ecoffet et al. 2021 keep one state a cell for the same
    reason)."""
    ranked = sorted(children, key=lambda c: c.progress - c.behind, reverse=True)
    if not cells or not ranked:
        return ranked
    by_cell: dict = {}
    for c in ranked:
        by_cell.setdefault((c.progress // CELL[0], c.y // CELL[1], c.ground), []).append(c)
    rounds = [[cell[i] for cell in by_cell.values() if i < len(cell)] for i in range(max(map(len, by_cell.values())))]
    return [c for r in rounds for c in r]


class Line(NamedTuple):
    """A line of the beam: its progress (x_pos, plus what the rooms it left had added), save state, agent actions,
    y_pos, room (MarioEnv's info "area"), x_pos, whether Mario stands on the ground (MarioEnv's "on_ground") and
    how far behind its progress it ranks (a castle maze's check ahead that it would fail: jax_mario.demo.mazes)."""

    progress: int
    state: object
    path: list
    y: int
    area: object
    x: int
    ground: object = None
    behind: int = 0


def _child(parent: Line, info: dict, state, path: list) -> Line | None:
    """The line after a macro from ``parent``: its progress grows with x_pos in the same room, and by a pixel
    through a pipe or warp into another room (whose x_pos starts anew: 1-2's exit pipe goes from 2,656 to 0);
    None for a line sent back over :data:`LOOPED` pixels in the same room, a castle maze's loop (SMB checks
    Mario's height at a few pages of 4-4, 7-4 and 8-4, and sends him back four pages when it is wrong), or for a
    line that check is bound to loop (:func:`jax_mario.demo.mazes.behind`, which also ranks a line not standing at
    the next check's height as if sent back already)."""
    x, y, area, ground = int(info["x_pos"]), int(info["y_pos"]), info.get("area"), info.get("on_ground")
    behind = mazes.behind(info.get("world"), info.get("stage"), mazes.read(info))
    if behind is None:  # world 7's third check will loop it
        return None
    if area != parent.area:
        return Line(parent.progress + max(x - parent.x, 1), state, path, y, area, x, ground, behind)
    if x < parent.x - LOOPED:
        return None
    return Line(parent.progress + x - parent.x, state, path, y, area, x, ground, behind)


class Found(NamedTuple):
    """What a search found: the agent actions (to the flag, or to the furthest state), whether they reach the
    flag, the depths searched, the furthest x_pos reached, why it stopped (one of :data:`STOPS`) and the depth
    from which it kept a state a cell (0: never stalled)."""

    actions: list
    flag: bool
    depth: int
    furthest_x: int
    stop: str
    cells_from: int = 0


STOPS = ("flag", "stalled", "time", "depth", "dead end")
PATIENCE = 50  # depths without a new furthest x_pos before a search gives up (~200 agent steps of no progress)
MAX_SECONDS = 1800.0  # find_demo's time limit: 1-1 takes ~5 min on the 2-core VM, the longest stages a few times that


def search(envs, macros: list[tuple[int, int]], max_depth: int = 400, beam: int = BEAM,
           progress=None, start: list[int] | None = None, patience: int | None = PATIENCE,
           max_seconds: float | None = None, backtrack: int = BACKTRACK) -> Found:
    """A beam search over ``macros`` from the level start (or from the state after the agent
    actions ``start``, which the path returned begins with) to the flag, or as far as it gets.

    Lines are ranked by their progress (:func:`_child`): x_pos, carried on through pipes into other rooms; a
    line a maze loops back is dropped like one that died.
    When every line of the beam dies (states in the air over a pit outrank one waiting at its edge),
    it goes back to the states the beam cut at the latest of the last ``backtrack`` depths, the
    next ``beam`` in rank. When the furthest x_pos has not grown for ``patience`` depths (a maze
    that loops back, a wall the macros cannot pass), it keeps the furthest state of each cell
    (:func:`_rank`) from then on, and stops "stalled" if that too gains nothing for ``patience``
    depths. It stops at the flag, after ``max_depth`` depths, when no line is left ("dead end") or
    after ``max_seconds``; its memory is the
    beam's states and the cut ones of ``backtrack`` depths, a few thousand save states at most.
    ``envs`` is one environment or several of the same level, which expand the beam's states in threads
    (nes-py releases the GIL while it emulates); their results are merged in the beam's order, so any
    number of them gives the same path. They must not truncate episodes (stall_steps None): a wait
    would end the search's episodes. Deterministic: the same level and macros give the same path
    (a time limit aside).
    """
    envs = envs if isinstance(envs, (list, tuple)) else [envs]
    _, info = envs[0].reset()
    for a in start or ():
        _, _, terminated, truncated, info = envs[0].step(int(a))
        if terminated or truncated:  # the start itself ends the episode: at the flag, or no way on
            return Found(list(start), bool(info["flag_get"]), 0, int(info["x_pos"]),
                         "flag" if info["flag_get"] else "dead end")
    x = int(info["x_pos"])
    frontier = [Line(x, envs[0].snapshot(), list(start or ()), int(info["y_pos"]), info.get("area"), x,
                     info.get("on_ground"))]
    best, best_depth, stop, depth, spares, cells_from = frontier[0], 0, "depth", 0, [], 0
    began = time.perf_counter()
    with ThreadPoolExecutor(max_workers=len(envs)) as pool:
        for depth in range(1, max_depth + 1):
            parts = [frontier[i::len(envs)] for i in range(len(envs))]
            played = list(pool.map(_expand, envs, parts, [macros] * len(envs)))
            children = {}
            for k, parent in enumerate(frontier):  # the beam's order, whichever thread played it
                for macro, (info, after, steps) in zip(macros, played[k % len(envs)][k // len(envs)]):
                    if info is None:
                        continue
                    path = parent.path + [macro[0]] * steps
                    if after is None:
                        return Found(path, True, depth, int(info["x_pos"]), "flag", cells_from)
                    child = _child(parent, info, after, path)
                    key = (child.area, child.x // 8, child.y // 16) if child else None
                    if child and key not in children:
                        children[key] = child
            ranked = _rank(list(children.values()), cells_from > 0)
            if ranked:
                if ranked[beam:] and backtrack:
                    spares = (spares + [ranked[beam:]])[-backtrack:]
            elif spares:  # every line died: back to the latest states the beam cut, the next in rank
                ranked = spares.pop()
                if ranked[beam:]:
                    spares.append(ranked[beam:])
            else:
                stop = "dead end"
                break
            frontier = ranked[:beam]
            top = max(frontier, key=lambda c: c.progress)  # frontier[0] but where a maze's check ranks it behind
            if top.progress > best.progress:
                best, best_depth = top, depth
            if progress is not None and depth % 20 == 0:
                progress(f"search: depth {depth}, x_pos {frontier[0].x} (furthest {best.x})")
            if patience is not None and depth - best_depth >= patience:
                if cells_from:
                    stop = "stalled"
                    break
                cells_from, best_depth = depth + 1, depth  # the second mode, with patience anew
            if max_seconds is not None and time.perf_counter() - began > max_seconds:
                stop = "time"
                break
    return Found(best.path, False, depth, best.x, stop, cells_from)
