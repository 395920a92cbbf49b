"""A wider beam from where the furthest line last stood: the search's last try on a stage it did not finish.

The beam search (jax_mario.demo.search) keeps 24 lines. Where the way on needs a wait (4-3's pulley lifts,
6-3's moving lifts: Mario stands on a ledge until a lift comes near), most of the beam goes to lines in the
air that outrank the waiting ones and fall, and the search stalls. Go-Explore's exploration phase returns to a
state it kept and explores from there (Ecoffet et al. 2021); here the search returns to the furthest line's
last standing state and searches again from it with a beam of :data:`WIDE_BEAM`, all of whose lines begin at
the wall, then, if that finds no way, from its last stand :data:`BACKS` steps further back. The first part of
the path is kept, so a wider search costs the depths after its restart, not the whole stage again. On 4-3 a
restart on the lift the furthest line last stood on (after agent step 122) gave the flag in 23 depths, and one
from 20 steps before it got no further than the first search in 40; on 6-3 the last stand still carried Mario's
run-up, and every line died.
"""

from __future__ import annotations

from jax_mario.demo.search import PATIENCE, Found, search

WIDE_BEAM = 64  # lines kept by the wider search (the first search keeps jax_mario.demo.search.BEAM = 24)
BACKS = (0, 32)  # agent steps before the furthest line's end that each restart must be, in order: its last stand,
# then one before it (a stand just before a fatal jump may still carry the run-up: 6-3's tree top)
STOPS = ("stalled", "dead end")  # the first search's stops after which the wider one runs (not "time" or "depth")


def restart_step(standing: list[bool], back: int) -> int:
    """How many of a path's agent actions the wider search replays before it begins: through the last step
    after which Mario stood (``standing[t]``) at least ``back`` steps before the path's end; 0, the level
    start, when he stood nowhere before that."""
    for t in range(len(standing) - 1 - back, -1, -1):
        if standing[t]:
            return t + 1
    return 0


def standing_after(env, actions: list[int]) -> list[bool]:
    """Whether Mario stands on the ground (MarioEnv's info ``on_ground``) after each of ``actions``, played from
    the level start."""
    env.reset()
    out = []
    for a in actions:
        _, _, _, _, info = env.step(int(a))
        out.append(bool(info.get("on_ground")))
    return out


def widen(envs, macros: list[tuple[int, int]], actions: list[int], max_depth: int = 400, beam: int = WIDE_BEAM,
          backs: tuple[int, ...] = BACKS, patience: int | None = PATIENCE, max_seconds: float | None = None,
          progress=None) -> tuple[Found, int]:
    """The search again with a beam of ``beam`` from the state after the first :func:`restart_step` of
    ``actions`` (a failed search's path to its furthest state) for each of ``backs`` in turn (a restart met
    before is skipped), until one reaches the flag; what the one that reached the flag found (else the one that
    got furthest, the earlier of a tie), with the depths of every wider search, and its prefix's length (its
    path begins with that prefix). ``envs``, ``patience`` and ``max_seconds`` as for
    :func:`jax_mario.demo.search.search` (the time limit is each wider search's own)."""
    env = envs[0] if isinstance(envs, (list, tuple)) else envs
    standing = standing_after(env, actions)
    best, tried, depths = None, [], 0
    for back in backs:
        kept = restart_step(standing, back)
        if kept in tried:
            continue
        tried.append(kept)
        found = search(envs, macros, max_depth, beam=beam, progress=progress, start=list(actions[:kept]),
                       patience=patience, max_seconds=max_seconds)
        depths += found.depth
        if best is None or found.flag or found.furthest_x > best[0].furthest_x:
            best = (found, kept)
        if found.flag:
            break
    return best[0]._replace(depth=depths), best[1]
