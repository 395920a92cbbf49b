"""A wider beam from where the furthest line last stood: the search's last try on a stage it did not finish.

The beam search (jax_mario.demo.search) keeps 24 lines. Where the way on needs a wait (4-3's pulley lifts,
6-3's moving lifts: Mario stands on a ledge until a lift comes near), most of the beam goes to lines in the
air that outrank the waiting ones and fall, and the search stalls. Go-Explore's exploration phase returns to a
state it kept and explores from there (Ecoffet et al. 2021); here the search returns to a state where the
furthest line stood near its end and searches again from it with a beam of :data:`WIDE_BEAM`, all of whose
lines begin there: each stand of its last :data:`WINDOW` agent steps in turn, the latest first, then those of
the window before. The first part of the path is kept, so a wider search costs the depths after its restart,
not the whole stage again. On 4-3 a restart on the lift the furthest line last stood on (after agent step 122)
gave the flag in 23 depths, where one a step later, or 20 steps earlier, got no further than the first search
in 100 and 40; on 6-3 the last stand still carried Mario's run-up, and every line died.
"""

from __future__ import annotations

import time

from jax_mario.demo.search import Found, search

WIDE_BEAM = 64  # lines kept by the wider search (the first search keeps jax_mario.demo.search.BEAM = 24)
BACKS = (0, 32)  # agent steps before the furthest line's end where each window of restarts ends, in order: its
# last WINDOW steps, then the WINDOW before (a stand just before a fatal jump may still carry the run-up: 6-3)
WINDOW = 32  # agent steps a window spans: each stand in it is a restart, the latest first
RESTARTS = 8  # restarts at most, each a search of its own
WIDE_PATIENCE = 20  # depths without a new furthest x_pos before a wider search moves on (the first search's: 50)
STOPS = ("stalled", "dead end")  # the first search's stops after which the wider one runs (not "time" or "depth")


def restart_steps(standing: list[bool], back: int, window: int = WINDOW) -> list[int]:
    """The prefixes (how many of a path's agent actions) the wider search starts from: one after each step where
    Mario stood (``standing[t]``) in the ``window`` steps that end ``back`` steps before the path's end; if he
    stood in none, after the last stand before them, or [0], the level start."""
    end = len(standing) - back
    kept = [t + 1 for t in range(max(end - window, 0), end) if standing[t]]
    if kept:
        return kept
    before = [t + 1 for t in range(max(end - window, 0)) if standing[t]]
    return before[-1:] or [0]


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
          backs: tuple[int, ...] = BACKS, window: int = WINDOW, restarts: int = RESTARTS,
          patience: int | None = WIDE_PATIENCE, max_seconds: float | None = None,
          progress=None) -> tuple[Found, int]:
    """The search again with a beam of ``beam`` from the state after each of :func:`restart_steps` of
    ``actions`` (a failed search's path to its furthest state), the windows of ``backs`` in turn and the latest
    stand of each first, ``restarts`` at most (a restart met before is skipped), until one reaches the flag or
    ``max_seconds`` (all of them together) are spent; what the one that reached the flag found (else the one
    that got furthest, the earlier of a tie), with the depths of every wider search, and its prefix's length
    (its path begins with that prefix). ``envs`` and ``patience`` as for :func:`jax_mario.demo.search.search`.
    A beam begun from one state, not from several: from 4-3's last four stands at once the lines of the
    furthest outranked those of the one that passes."""
    env = envs[0] if isinstance(envs, (list, tuple)) else envs
    standing = standing_after(env, actions)
    order = []
    for back in backs:
        order += [k for k in reversed(restart_steps(standing, back, window)) if k not in order]
    best, depths, began = None, 0, time.perf_counter()
    for kept in order[:restarts]:
        left = None if max_seconds is None else max_seconds - (time.perf_counter() - began)
        if left is not None and left <= 0 and best is not None:
            break
        found = search(envs, macros, max_depth, beam=beam, progress=progress, start=list(actions[:kept]),
                       patience=patience, max_seconds=left)
        depths += found.depth
        if best is None or found.flag or found.furthest_x > best[0].furthest_x:
            best = (found, kept)
        if found.flag:
            break
    return best[0]._replace(depth=depths), best[1]
