"""Refreshed frontier cells (--restart-refresh): a later state replaces a cell's, as a new version
with a save-state key of its own; by hand, on the emulator and through a checkpoint. Exact resume
with refreshes: tests/starts/test_restart_failures.py (corridor) and the every-lever Mario resume
in tests/starts/test_restarts.py."""

import json

import numpy as np
import pytest
from runs import train
from test_restarts import Recorder, run_actions

from jax_mario.envs.actors import ThreadActors
from jax_mario.envs.mario import make_env
from jax_mario.starts.frontier import Archive, FrontierRestarts


def test_keys_by_version_by_hand():
    a = Archive(10)
    assert a.offer_key(3) == 3  # a new cell is offered under its plain key, as before the refresh
    a.add(3, [1, 1], 31)
    assert (a.key(3), a.offer_key(3)) == (3, (3, 1))
    a.add(3, [4], 33)  # add keeps the first state, as before
    assert a.cells[3].path == [1, 1]
    a.replace(3, [2, 2, 2], 35)
    c = a.cells[3]
    assert (c.path, c.x_pos, c.version) == ([2, 2, 2], 35, 1)
    assert (a.key(3), a.key(3, 0), a.offer_key(3)) == ((3, 1), 3, (3, 2))


def test_a_refresh_replaces_the_state_once_it_survives_and_the_restart_returns_to_it():
    r, actors = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, refresh=1.0), Recorder()
    r.after_step(actors, 0, [1], 12, ended=False)  # offers cell 1
    r.after_step(actors, 0, [1, 1], 15, ended=False)  # commits it; offers a refresh of cell 1
    assert actors.calls == [("save", 0, 1), ("save", 0, (1, 1))]
    assert (r.archive.cells[1].path, r.archive.cells[1].version) == ([1], 0)
    r.after_step(actors, 0, [1, 1, 4], 23, ended=False)  # the refresh survived: committed; cell 2 offered
    assert actors.calls[2:] == [("forget", 0, 1), ("save", 0, 2)]
    c = r.archive.cells[1]
    assert (c.path, c.x_pos, c.version) == ([1, 1], 15, 1)
    r.after_step(actors, 0, [1, 1, 4, 0], 2, ended=True)  # cell 2's offer dies with the episode
    assert actors.calls[-1] == ("forget", 0, 2) and list(r.archive.cells) == [1]
    assert r.start(actors, 0) is not None
    assert actors.calls[-1] == ("restore", 0, (1, 1), [1, 1]) and r.path(0) == [1, 1]


def test_a_refresh_that_does_not_survive_leaves_the_cell_as_it_was():
    r, actors = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, refresh=1.0), Recorder()
    r.after_step(actors, 0, [1], 12, ended=False)
    r.after_step(actors, 0, [1, 1], 15, ended=False)  # a refresh of cell 1 on offer
    r.after_step(actors, 0, [1, 1, 2], 15, ended=True)  # died: withdrawn under its own key
    assert actors.calls[-1] == ("forget", 0, (1, 1))
    c = r.archive.cells[1]
    assert (c.path, c.x_pos, c.version) == ([1], 12, 0)


def test_a_cell_on_offer_in_one_stream_is_not_offered_in_another():
    r, actors = FrontierRestarts(2, prob=1.0, cell_width=10, every=1, seed=0, refresh=1.0), Recorder()
    r.after_step(actors, 0, [1], 12, ended=False)
    r.after_step(actors, 0, [1, 1], 14, ended=False)  # stream 0 offers a refresh of cell 1
    r.after_step(actors, 1, [3], 16, ended=False)  # stream 1 in cell 1 too: nothing
    assert actors.calls == [("save", 0, 1), ("save", 0, (1, 1))]


def _save_point_draws(refresh: float, visits: int) -> tuple[int, dict, list]:
    """Over ``visits`` save points in one archived cell: the refreshes offered, the generator's state
    after them, and the 40 starts drawn next."""
    r, actors = FrontierRestarts(1, prob=0.5, cell_width=1000, every=1, seed=7, refresh=refresh), Recorder()
    r.after_step(actors, 0, [1], 5, ended=False)
    for t in range(2, visits + 2):
        r.after_step(actors, 0, [1] * t, 5, ended=False)
    offers = sum(1 for call in actors.calls if call[0] == "save") - 1
    rng = r.rng.bit_generator.state
    return offers, rng, [r.start(actors, 0) is not None for _ in range(40)]


def test_the_draws_are_seeded_and_made_only_with_the_lever_on():
    offers, _, starts = _save_point_draws(0.3, 400)
    # An offer is committed at the next save point, which then draws again: Binomial(400, 0.3),
    # mean 120, sd 9.2.
    assert 85 < offers < 155
    assert _save_point_draws(0.3, 400)[::2] == (offers, starts)
    off, rng, _ = _save_point_draws(0.0, 400)
    assert off == 0
    assert rng == FrontierRestarts(1, prob=0.5, cell_width=1000, every=1, seed=7).rng.bit_generator.state


def test_versions_travel_in_the_checkpoint_and_an_older_state_loads_as_version_0():
    r, actors = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, refresh=1.0), Recorder()
    for t, x in enumerate([12, 15, 23, 24], start=1):
        r.after_step(actors, 0, [1] * t, x, ended=False)
    copy = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, refresh=1.0)
    copy.load_state(json.loads(json.dumps(r.state())))
    assert copy.archive.cells == r.archive.cells and copy.archive.cells[1].version == 1
    old = json.loads(json.dumps(r.state()))
    for _, cell in old["archive"]["cells"]:
        del cell["version"]
    copy.load_state(old)
    assert all(c.version == 0 for c in copy.archive.cells.values())


def test_on_the_emulator_a_refreshed_cell_returns_to_its_new_state_saved_or_replayed():
    """Mario's save states under versioned keys: the restore of a refreshed cell is the state at the
    end of its new path, from the cached save and by replaying the path in fresh actors alike."""
    r = FrontierRestarts(1, prob=1.0, cell_width=64, every=4, seed=0, refresh=1.0)
    actors, fresh = ThreadActors(make_env, 1), ThreadActors(make_env, 1)
    try:
        actors.reset(seed=0)
        actions = []
        for a in run_actions(60):
            _, _, _, terminated, truncated, infos = actors.step([a])
            actions.append(a)
            assert not (terminated[0] or truncated[0])
            r.after_step(actors, 0, actions, int(infos[0]["x_pos"]), ended=False)
        refreshed = [k for k, c in r.archive.cells.items() if c.version > 0]
        assert refreshed, "60 steps of 4-step save points in 64-px cells revisit some cell"
        cell = refreshed[0]
        key, path = r.archive.key(cell), r.archive.cells[cell].path
        assert key in actors.saves and cell not in actors.saves  # the replaced version's save is gone
        fresh.reset(seed=0)
        o1, i1 = actors.restore(0, key, path)
        o2, i2 = fresh.restore(0, key, path)  # no save: replays the new path
        np.testing.assert_array_equal(o1, o2)
        assert i1 == i2 and i1["x_pos"] == r.archive.cells[cell].x_pos
    finally:
        actors.close()
        fresh.close()


@pytest.mark.parametrize("value", ["1.5", "-0.1"])
def test_a_bad_refresh_exits_2_in_one_line(tmp_path, capsys, value):
    with pytest.raises(SystemExit) as e:
        train(tmp_path / "run", "--env", "corridor", "--restarts", "frontier", "--restart-refresh", value)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--restart-refresh: must be in [0, 1]" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()
