"""A wider beam from where the furthest line last stood: the search's last try on a stage it did not finish.

The beam search (jax_mario.demo.search) keeps 24 lines. Where the way on needs a wait (4-3's pulley lifts,
6-3's moving lifts: Mario stands on a ledge until a lift comes near), most of the beam goes to lines in the
air that outrank the waiting ones and fall, and the search stalls. Go-Explore's exploration phase returns to a
state it kept and explores from there (Ecoffet et al. 2021); here the search returns to the furthest line's
last standing state some way before its end and searches again from it with a beam of :data:`WIDE_BEAM`. The
first part of the path is kept, so the wider search costs the depths after the restart, not the whole stage
again (4-3, from its furthest line's stand at agent step 123: the flag 23 depths later).
"""

from __future__ import annotations

from jax_mario.demo.search import PATIENCE, Found, search

WIDE_BEAM = 64  # lines kept by the wider search (the first search keeps jax_mario.demo.search.BEAM = 24)
BACK = 32  # agent steps before the furthest line's end that its restart must be: a stand just before a fatal
# jump still carries the run-up (6-3: Mario slides off the tree top he landed on, whatever he does)
STOPS = ("stalled", "dead end")  # the first search's stops after which the wider one runs (not "time" or "depth")


def restart_step(standing: list[bool], back: int = BACK) -> int:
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
          back: int = BACK, patience: int | None = PATIENCE, max_seconds: float | None = None,
          progress=None) -> tuple[Found, int]:
    """The search again with a beam of ``beam``, from the state after the first :func:`restart_step` of
    ``actions`` (a failed search's path to its furthest state); what it found, whose path begins with that
    prefix, and the prefix's length. ``envs``, ``patience`` and ``max_seconds`` as for
    :func:`jax_mario.demo.search.search` (the time limit is the wider search's own)."""
    env = envs[0] if isinstance(envs, (list, tuple)) else envs
    kept = restart_step(standing_after(env, actions), back)
    found = search(envs, macros, max_depth, beam=beam, progress=progress, start=list(actions[:kept]),
                   patience=patience, max_seconds=max_seconds)
    return found, kept
