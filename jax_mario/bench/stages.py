"""``bench.py stages``: the demonstration's search on a list of stages, as a table (issue 39).

For each stage: whether the search (jax_mario.demo.search) found a path to the stage's end
(gym-super-mario-bros' ``flag_get``: the flagpole, or the axe in a castle), its length in agent
steps, the depths and seconds it took, the furthest x_pos it reached and why it stopped. Every
search is kept in the demonstration cache that training reads (``DIR/.demo-cache`` beside a run
directory), so ``bin/train.py --preset demo --world W --stage S`` starts from it, and a stage
already searched is read back rather than searched again.
"""

from __future__ import annotations

from pathlib import Path

from jax_mario.config import STAGES, WORLDS


def parse_stages(items: list[str]) -> list[tuple[int, int]]:
    """``["1-2", "4-4"]`` -> [(1, 2), (4, 4)]; ``["all"]``: the 32 in order; ``["2"]``: world 2's four.
    ValueError naming the first that is not a stage."""
    if items == ["all"]:
        return [(w, s) for w in WORLDS for s in STAGES]
    stages = []
    for item in items:
        world, dash, stage = item.partition("-")
        try:
            w, ss = int(world), [int(stage)] if dash else list(STAGES)
        except ValueError:
            w, ss = 0, []
        if w not in WORLDS or not ss or any(s not in STAGES for s in ss):
            raise ValueError(f"invalid stage {item!r}: valid choices are W-S with W in 1..8 and S in 1..4, "
                             "a world W alone, or 'all'")
        stages += [(w, s) for s in ss if (w, s) not in stages]
    return stages


def search_stages(stages: list[tuple[int, int]], cache_dir: Path, max_seconds: float, progress=print,
                  actions: str = "paper", reward: str = "paper", frame_skip: int = 4) -> list[dict]:
    """Each stage's search (cached in ``cache_dir``), one row a stage, in order."""
    from jax_mario.demo.cache import cached_demo, demo_summary

    rows = []
    for world, stage in stages:
        progress(f"{world}-{stage}: searching ...")
        demo, cached = cached_demo(cache_dir, world, stage, actions, reward, frame_skip,
                                   progress=lambda line, tag=f"{world}-{stage}": progress(f"{tag}: {line}"),
                                   max_seconds=max_seconds)
        rows.append({"stage": f"{world}-{stage}", "flag": demo.flag, "agent_steps": len(demo),
                     "depths": demo.depth, "seconds": demo.search_seconds, "furthest_x": max(demo.x_pos, default=0),
                     "stop": demo.stop or ("flag" if demo.flag else ""), "cells_from": demo.cells_from,
                     "widened_from": demo.widened_from, "cached": cached})
        progress(f"{world}-{stage}: {demo_summary(demo)}" + (" (cached)" if cached else ""))
    return rows


def print_stages(rows: list[dict]) -> None:
    """The table, in markdown, and how many stages have a path."""
    print("| stage | path to the end | agent steps | depths | search (s) | furthest x_pos | stopped |")
    print("| --- | --- | ---: | ---: | ---: | ---: | --- |")
    for r in rows:
        cells = f", a state a cell from depth {r['cells_from']}" if r.get("cells_from") else ""
        if r.get("widened_from") is not None:
            cells += f", a wider beam from agent step {r['widened_from']}"
        print(f"| {r['stage']} | {'yes' if r['flag'] else 'no'} | {r['agent_steps']} | {r['depths']} | "
              f"{r['seconds']:.0f} | {r['furthest_x']} | {r['stop']}{cells}{' (cached)' if r['cached'] else ''} |")
    print(f"\n{sum(r['flag'] for r in rows)} of {len(rows)} stages have a path to their end.")
