"""The agent that ships with the project (models/ddqn-1-1.msgpack, issue 23) clears 1-1.

It is a demo-preset run's best snapshot, exported with bin/export.py; the README's first
screen shows its greedy episode. The emulator is deterministic, so at epsilon 0 the one
episode below is the README's GIF, frame for frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from jax_mario.cli.evaluate import evaluate_main

MODEL = Path(__file__).resolve().parents[2] / "models" / "ddqn-1-1.msgpack"


def test_the_shipped_agent_was_trained_on_1_1_with_its_config_beside_it():
    record = json.loads(MODEL.with_suffix(".json").read_text())
    config = record["config"]
    assert (config["world"], config["stage"], config["actions"]) == (1, 1, "paper")
    assert record["model"]["params"] == "best" and record["model"]["chosen_by"]["greedy_flag"] == 1


def test_the_shipped_agent_clears_1_1_greedily_on_the_emulator(capsys):
    assert evaluate_main([str(MODEL), "--episodes", "1", "--epsilon", "0", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    (episode,) = result["per_episode"]
    assert result["win_rate"] == 1.0 and episode["flag_get"]
    assert episode["max_x_pos"] > 3100  # the flagpole stands at x_pos ~3,160


def test_sticky_actions_knock_the_shipped_agent_off_its_path(capsys):
    """Under Machado et al.'s sticky actions (p = 0.25) the same greedy policy loses what it wins on the
    deterministic emulator (the bench measured 1 % there): the draws are seeded, so twice is the same."""
    argv = [str(MODEL), "--episodes", "2", "--epsilon", "0", "--sticky", "0.25", "--seed", "0", "--json"]
    results = []
    for _ in range(2):
        assert evaluate_main(argv) == 0
        results.append(json.loads(capsys.readouterr().out))
    assert results[0]["per_episode"] == results[1]["per_episode"]
    assert results[0]["sticky"] == 0.25 and results[0]["win_rate"] < 1.0
    assert min(e["max_x_pos"] for e in results[0]["per_episode"]) < 3100


@pytest.mark.parametrize("value", ["1", "-0.1", "1.5"])
def test_a_sticky_probability_outside_0_1_is_one_line_naming_the_range(value, capsys):
    with pytest.raises(SystemExit) as e:
        evaluate_main([str(MODEL), "--sticky", value])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "--sticky" in err and "[0, 1)" in err
