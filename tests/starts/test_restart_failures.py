"""Failure weights of the frontier restarts (Salimans & Chen 2018): by hand, in the archive's
bookkeeping, through a checkpoint, and in a resumed run against one in one go."""

import json

import numpy as np
import pytest
from runs import resumed_equals_one_go
from test_restarts import CORRIDOR, Recorder

from jax_mario.starts.frontier import (
    FAILURE_DECAY,
    Archive,
    FrontierRestarts,
    failure_weights,
)


def test_failure_weights_by_hand():
    """W(c) = 1 + sum_j f_j [0 <= j - c <= span]: a failure weighs on its own cell and the span before it."""
    # span 1: cell 0 is 2 and 4 cells before the failures (neither), cell 1 one before cell 2's,
    # cell 3 one before cell 4's and one after cell 2's, cell 5 after both.
    np.testing.assert_allclose(failure_weights([0, 1, 3, 5], [2, 4], [1.0, 0.5], span=1), [1.0, 2.0, 1.5, 1.0])
    np.testing.assert_allclose(failure_weights([2, 4], [2, 4], [1.0, 0.5], span=0), [2.0, 1.5])
    np.testing.assert_allclose(failure_weights([0, 7], [], [], span=3), [1.0, 1.0])  # no failure yet: uniform


def test_the_archive_decays_failures_and_ignores_flags():
    a = Archive(100, "failures", reach=200)  # a failure weighs on the 2 cells before its own, and its own
    a.fail(250, flag=False)
    a.fail(260, flag=False)
    a.fail(3000, flag=True)  # a from-start flag decays the failures and adds none
    a.fail(120, flag=False)
    f2 = (1 * FAILURE_DECAY + 1) * FAILURE_DECAY * FAILURE_DECAY
    assert a.failures.keys() == {1, 2}
    np.testing.assert_allclose([a.failures[1], a.failures[2]], [1.0, f2])
    for cell in range(4):
        a.add(cell, [cell], 100 * cell)
    keys, p = a.probabilities()
    w = np.array([1 + 1 + f2, 1 + 1 + f2, 1 + f2, 1.0])  # cell 2: its own failures, cell 1's is behind it
    assert keys == [0, 1, 2, 3]
    np.testing.assert_allclose(p, w / w.sum())


def test_from_start_ends_count_as_failures_and_travel_in_the_state():
    r, actors = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, weights="failures", reach=20), Recorder()
    for t, x in enumerate([10, 20, 35], start=1):
        r.after_step(actors, 0, list(range(t)), x, ended=False)
    r.after_step(actors, 0, [0, 1, 2, 3], 33, ended=True)  # a from-start death: its furthest x_pos is 35
    assert r.archive.failures == {3: 1.0}
    assert r.start(actors, 0) is not None  # restarted: its end is an outcome at its cell, not a failure
    r.after_step(actors, 0, [9], 60, ended=True)
    assert r.archive.failures == {3: 1.0}
    copy = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, weights="failures", reach=20)
    copy.load_state(json.loads(json.dumps(r.state())))
    assert copy.archive.failures == r.archive.failures and copy.archive.cells == r.archive.cells
    old = json.loads(json.dumps(r.state()))
    del old["archive"]["failures"]  # a checkpoint from before the failure weights
    copy.load_state(old)
    assert copy.archive.failures == {}


def test_a_bad_weight_name_lists_the_failures_too():
    with pytest.raises(ValueError, match="unknown cell weights 'deaths': valid choices are 'count', 'difficulty', "
                       "'failures'"):
        Archive(10, "deaths")


def test_resume_with_failure_weights_and_refreshed_cells_equals_one_go(tmp_path):
    """Two corridor environments, restarts drawn by failures from cells refreshed half the time:
    200 + resume + 200 agent steps = 400 in one go, the checkpoint's failures are those of the
    logged from-start episodes, and cells were refreshed."""
    flags = [*CORRIDOR, "--restart-weights", "failures", "--restart-reach", "3", "--num-envs", "2",
             "--restart-refresh", "0.5", "--episodes", "100000"]
    one = resumed_equals_one_go(tmp_path, flags)
    expected: dict[int, float] = {}
    for r in (r for r in one if r["restarted"] == "0"):
        expected = {j: f * FAILURE_DECAY for j, f in expected.items()}
        if r["flag_get"] != "1":
            expected[int(r["max_x_pos"])] = expected.get(int(r["max_x_pos"]), 0.0) + 1.0  # 1-px cells
    saved = json.loads((tmp_path / "one" / "checkpoint" / "step-0000000400" / "progress.json").read_text())
    failures = {int(j): f for j, f in saved["progress"]["restarts"]["archive"]["failures"]}
    assert len(expected) > 1 and failures.keys() == expected.keys()
    np.testing.assert_allclose([failures[j] for j in sorted(expected)], [expected[j] for j in sorted(expected)])
    assert max(c["version"] for _, c in saved["progress"]["restarts"]["archive"]["cells"]) > 0
