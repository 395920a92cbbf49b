"""The perturbation probe (jax_mario.playback.perturbation, bin/perturb.py): one wrong action off the greedy path.

Its branches start from save states taken along the greedy episode; the oracle here replays each
from the level start instead (the greedy actions up to its step, its wrong action, then the
greedy policy), with no save state at all, on the shipped agent and the real emulator.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jax_mario.cli.common import params_source
from jax_mario.cli.perturb import perturb_main
from jax_mario.playback.perturbation import greedy_path, probe, summarize
from jax_mario.storage.checkpoint import load_params
from jax_mario.training.evaluation import Players

MODEL = Path(__file__).resolve().parents[2] / "models" / "ddqn-1-1.msgpack"


@pytest.fixture(scope="module")
def players():
    config, path, dueling = params_source(MODEL)
    players = Players(config, 4)
    yield players, load_params(path, players.num_actions, dueling)
    players.close()


@pytest.fixture(scope="module")
def path(players):
    """The shipped agent's greedy episode (starts, actions, row), played once for the module."""
    ps, params = players
    return greedy_path(ps.envs[0], ps.q_fn, params)


def replayed(players, params, prefix: list[int], action: int, horizon: int) -> dict:
    """The oracle: from reset, the actions of ``prefix``, then ``action``, then greedy for ``horizon`` steps."""
    env = players.envs[0]
    obs, info = env.reset()
    done, max_x, length = False, int(info["x_pos"]), 0
    for a in [*prefix, action]:
        obs, _, terminated, truncated, info = env.step(a)
        max_x, length, done = max(max_x, int(info["x_pos"])), length + 1, terminated or truncated
    while not done and length < len(prefix) + 1 + horizon:
        greedy = int(np.asarray(players.q_fn(params, obs[None])).argmax(axis=-1)[0])
        obs, _, terminated, truncated, info = env.step(greedy)
        max_x, length, done = max(max_x, int(info["x_pos"])), length + 1, terminated or truncated
    outcome = "flag" if info["flag_get"] else "lost" if done else "alive"
    return {"outcome": outcome, "end_x": max_x, "steps_after": length - len(prefix) - 1}


def test_the_greedy_path_is_the_shipped_agents_clear(path):
    starts, actions, greedy = path
    assert greedy["flag_get"] and greedy["length"] == len(actions) == len(starts)
    assert [s.length for s in starts] == list(range(len(actions)))


def test_every_branch_is_the_episode_replayed_from_the_level_start(players, path):
    ps, params = players
    every, horizon = 200, 30  # steps 0 and 200: each oracle replays its prefix from the level start
    greedy, rows = probe(ps, params, every=every, horizon=horizon, chunk=3)  # 8 branches: 3 chunks, one short
    _, actions, _ = path
    steps = list(range(0, len(actions), every))
    assert [(r["step"], r["action"]) for r in rows] == [(t, a) for t in steps for a in range(5) if a != actions[t]]
    for r in rows:
        oracle = replayed(ps, params, actions[:r["step"]], r["action"], horizon)
        assert {k: r[k] for k in oracle} == oracle, r
        assert r["greedy"] == actions[r["step"]]
    assert any(r["outcome"] == "alive" for r in rows)


def test_a_branch_played_to_its_end_ends_in_a_flag_or_a_loss(players, path):
    ps, params = players
    _, rows = probe(ps, params, every=150)
    _, actions, _ = path
    assert {r["outcome"] for r in rows} <= {"flag", "lost"}
    r = rows[-1]
    oracle = replayed(ps, params, actions[:r["step"]], r["action"], 10**6)
    assert {k: r[k] for k in oracle} == oracle


def test_the_summary_by_hand():
    rows = [{"step": 0, "action": 1, "outcome": "lost", "steps_after": 3},
            {"step": 0, "action": 2, "outcome": "flag", "steps_after": 200},
            {"step": 2, "action": 0, "outcome": "lost", "steps_after": 40},
            {"step": 2, "action": 1, "outcome": "lost", "steps_after": 12}]
    s = summarize({"flag_get": True}, rows, num_actions=3, every=2, epsilon=0.1)
    assert s["lost"] == 0.75 and s["lost_within_quick"] == 0.25
    assert s["lost_by_action"] == {0: 1.0, 1: 1.0, 2: 0.0}
    # step 0: 1 of 3 actions loses; step 2: 2 of 3; each sampled step stands for 2 steps.
    assert s["predicted_win_rate"] == pytest.approx((1 - 0.1 / 3) ** 2 * (1 - 0.2 / 3) ** 2)
    assert summarize({"flag_get": False}, rows, 3, 2)["predicted_win_rate"] == 0.0
    assert "predicted_win_rate" not in summarize({"flag_get": True}, rows, 3, 2, horizon=50)


@pytest.mark.parametrize("flags, message", [
    (["--every", "0"], "invalid --every 0: must be >= 1"),
    (["--horizon", "-1"], "invalid --horizon -1: must be >= 1"),
    (["--epsilon", "2"], "invalid --epsilon 2.0: must be in [0, 1]"),
    (["--params", "worst"], "invalid choice: 'worst'"),
])
def test_bad_flags_exit_2_naming_the_valid_range(flags, message, capsys):
    with pytest.raises(SystemExit) as e:
        perturb_main([str(MODEL), *flags])
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_the_command_writes_its_branches_and_summary(tmp_path, capsys):
    out = tmp_path / "branches.csv"
    assert perturb_main([str(MODEL), "--every", "100", "--horizon", "5", "--slots", "2", "--csv", str(out),
                         "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    lines = out.read_text().splitlines()
    assert lines[0] == "step,x_pos,greedy,action,outcome,end_x,steps_after"
    sampled = len(range(0, result["greedy"]["length"], 100))  # steps 0, 100, 200, ... of its greedy path
    assert sampled >= 3 and len(lines) - 1 == result["branches"] == sampled * 4 and result["horizon"] == 5
    assert perturb_main([str(tmp_path / "missing.msgpack")]) == 1
