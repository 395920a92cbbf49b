"""``bench.py stages`` (jax_mario.bench.stages, issue 39): the search's table over stages, cached per stage."""

import json
import shutil
from pathlib import Path

import pytest

from jax_mario.bench.stages import parse_stages
from jax_mario.cli.bench import main as bench_main

DATA = Path(__file__).resolve().parents[1] / "data"  # the search's 1-1 demonstration (made 2026-12-17)


@pytest.mark.parametrize("items, want", [
    (["1-2", "4-4"], [(1, 2), (4, 4)]),
    (["2"], [(2, 1), (2, 2), (2, 3), (2, 4)]),
    (["1-1", "1"], [(1, 1), (1, 2), (1, 3), (1, 4)]),  # a stage named twice is searched once
])
def test_parse_stages(items, want):
    assert parse_stages(items) == want


def test_all_is_the_32_stages_in_order():
    got = parse_stages(["all"])
    assert len(got) == 32 and got[0] == (1, 1) and got[-1] == (8, 4) and len(set(got)) == 32


@pytest.mark.parametrize("bad", ["9-1", "1-5", "x", "1-", "0"])
def test_a_bad_stage_exits_2_naming_the_valid_choices(bad, capsys):
    with pytest.raises(SystemExit) as e:
        bench_main(["stages", bad])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert e.value.code == 2 and f"invalid stage {bad!r}" in err and "W in 1..8 and S in 1..4" in err


def test_a_bad_action_set_exits_2_naming_the_valid_choices(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        bench_main(["stages", "4-4", "--actions", "leftish", "--cache", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert e.value.code == 2 and "'leftish'" in err and all(a in err for a in ("paper", "simple", "complex"))
    assert not any(tmp_path.iterdir())  # nothing searched, nothing written


def test_the_table_of_two_short_searches_and_a_cached_one(tmp_path, capsys):
    shutil.copy(DATA / "demo-1-1-paper-skip4-paper.json", tmp_path)
    flags = ["stages", "1-4", "4-4", "1-1", "--cache", str(tmp_path), "--max-seconds", "0.5", "--json"]
    assert bench_main(flags) == 0
    rows = {r["stage"]: r for r in json.loads(capsys.readouterr().out)["stages"]}
    assert list(rows) == ["1-4", "4-4", "1-1"]
    for stage in ("1-4", "4-4"):  # cut by the time limit after a depth or more, each kept in the cache
        r = rows[stage]
        assert (r["flag"], r["stop"], r["cached"]) == (False, "time", False) and r["depths"] >= 1
        assert r["seconds"] >= 0.5 and r["furthest_x"] > 0 and r["agent_steps"] >= 2
        assert r["widened_from"] is None  # a time limit's stop gets no wider search
    assert (rows["1-1"]["flag"], rows["1-1"]["agent_steps"], rows["1-1"]["cached"]) == (True, 304, True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "demo-1-1-paper-skip4-paper.json", "demo-1-4-paper-skip4-paper.json", "demo-4-4-paper-skip4-paper.json"]
    # Again with the same limit: every stage read back, none searched again; the markdown table.
    assert bench_main(flags[:-1]) == 0
    out = capsys.readouterr().out
    assert "| 1-4 | no |" in out and "time (cached)" in out and "1 of 3 stages have a path to their end." in out


def test_the_tables_row_says_where_a_wider_search_began(capsys):
    from jax_mario.bench.stages import print_stages

    row = {"stage": "4-3", "flag": True, "agent_steps": 253, "depths": 154, "seconds": 784.0, "furthest_x": 2345,
           "stop": "flag", "cells_from": 82, "widened_from": 103, "cached": False}
    print_stages([row, {**row, "stage": "1-1", "cells_from": 0, "widened_from": None}])
    out = capsys.readouterr().out
    assert ("| 4-3 | yes | 253 | 154 | 784 | 2345 | flag, a state a cell from depth 82, a wider beam from agent "
            "step 103 |") in out
    assert "| 1-1 | yes | 253 | 154 | 784 | 2345 | flag |" in out and "2 of 2 stages have a path" in out
