"""Repaired demonstrations (jax_mario.demo.repairs, ``--demo-repairs``): the search's corrections of one
wrong action, on the real emulator, into the demonstration's store."""

import json
from pathlib import Path

import numpy as np
import pytest

from jax_mario.config import Config
from jax_mario.demo import cache, repairs, search
from jax_mario.envs.mario import make_env
from jax_mario.presets import apply_preset
from jax_mario.replay.demonstration import fill_store
from jax_mario.training.build import make_demo, make_environment, make_replay

DATA = Path(__file__).resolve().parents[1] / "data"  # the search's 304-step demonstration of 1-1


@pytest.fixture(scope="module")
def shown():
    found, cached = cache.cached_demo(DATA, 1, 1, "paper", "paper", 4)
    assert cached and len(found) == 304
    return found


@pytest.fixture(scope="module")
def repair(shown):
    """One repair 24 steps before the flag: a short search."""
    (r,) = repairs.find_repairs(shown, [280], seed=3)
    return r


def test_repair_points_spread_evenly_without_the_ends():
    assert repairs.repair_points(304, 3) == [76, 152, 228]
    assert repairs.repair_points(304, 1) == [152]
    assert repairs.repair_points(3, 8) == [0, 1, 2]  # round((k + 1) 3 / 9): repeats and the end dropped


def test_the_wrong_action_is_any_other_uniformly():
    rng = np.random.default_rng(0)
    for shown_action in range(5):
        draws = np.array([repairs.wrong_action(shown_action, 5, rng) for _ in range(4000)])
        counts = np.bincount(draws, minlength=5)
        assert counts[shown_action] == 0
        assert np.all(np.abs(np.delete(counts, shown_action) / 4000 - 0.25) < 0.03)


def test_a_search_from_a_start_returns_a_path_that_begins_with_it(shown):
    env = make_env(1, 1, "paper", "paper", 4)
    try:  # a start that reaches the flag itself: returned as it is
        found = search.search(env, search.macros_for("paper"), start=shown.actions)
        assert (found.actions, found.flag, found.stop) == (list(shown.actions), True, "flag")
    finally:
        env.close()


def test_a_repair_reaches_the_flag_from_one_wrong_action_on_the_emulator(shown, repair):
    assert repair.flag and repair.at == 280 and repair.shown_from == 281
    assert repair.actions[:280] == shown.actions[:280]
    assert repair.actions[280] == repair.wrong != shown.actions[280]
    env = make_env(1, 1, "paper", "paper", 4)
    try:
        xs, _, flag = cache.replay(env, repair.actions)
    finally:
        env.close()
    assert flag and xs[-1] >= 3150


def test_the_store_keeps_the_demonstration_and_each_repair_after_its_wrong_action(shown, repair):
    config = Config(**apply_preset("demo", {}))  # the demo preset's pipeline: its stall truncation too
    lost = repairs.Repair(100, 0, shown.actions[:150], False, 1.0)  # no way on: left out
    env = make_environment(config)
    try:
        store = fill_store(env, shown.actions, 0, config.n_step, config.gamma, [repair, lost])
    finally:
        env.close()
    tail = repair.actions[repair.shown_from:]
    assert len(store) == 304 + len(tail)
    assert store.action[:304].tolist() == list(shown.actions) and store.action[304:].tolist() == tail
    # Two episodes, each ending at the flag: the demonstration's and the repair's (n-step: the last n
    # transitions of each reach its end).
    n = config.n_step
    assert store.done[:304 - n].sum() == 0 and store.done[304 - n:304].tolist() == [1] * n
    assert store.done[-n:].tolist() == [1] * n and store.done[304:-n].sum() == 0
    assert store.reward[-1] > 0


def test_repairs_are_cached_beside_the_demonstration_and_only_for_it(shown, repair, tmp_path):
    path = repairs.repairs_path(tmp_path, shown, 1)
    assert path.name == "demo-1-1-paper-skip4-paper-repairs1.json"
    path.write_text(json.dumps({"format": repairs.FORMAT, "demo": list(shown.actions), "seed": 0,
                                "repairs": [repair.__dict__]}))
    got, cached = repairs.cached_repairs(tmp_path, shown, 1)
    assert cached and got == [repair]
    assert repairs.read_cached(path, shown, seed=1) is None  # other draws
    other = cache.Demo(**{**shown.__dict__, "actions": shown.actions[:-1] + [0]})
    assert repairs.read_cached(path, other, seed=0) is None  # another demonstration


def test_a_run_with_repairs_holds_them_in_its_store(shown, repair, tmp_path):
    cache = tmp_path / ".demo-cache"
    cache.mkdir()
    (cache / "demo-1-1-paper-skip4-paper.json").write_text((DATA / "demo-1-1-paper-skip4-paper.json").read_text())
    repairs.repairs_path(cache, shown, 1).write_text(json.dumps(
        {"format": repairs.FORMAT, "demo": list(shown.actions), "seed": 0, "repairs": [repair.__dict__]}))
    config = Config(**apply_preset("demo", {"demo_repairs": 1}))
    lines = []
    found = make_demo(config, cache, lines.append)
    assert found.repairs == (repair,) and "repairs: 1 of 1 reach the flag" in lines[-1]
    replay = make_replay(config.replace(buffer_size=64), (4, 84, 84), found)
    assert len(replay.store) == 304 + len(repair.actions) - repair.shown_from


@pytest.mark.parametrize("flags, message", [
    ({"demo_repairs": -1, "demo": "search"}, "must be >= 0"),
    ({"demo_repairs": 2}, "give --demo search too"),
])
def test_bad_repairs_are_one_line_errors(flags, message):
    with pytest.raises(ValueError, match=message):
        Config(**flags)
