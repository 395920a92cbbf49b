"""The stage agents that ship beside models/ddqn-1-1.msgpack (issue 39): models/ddqn-W-S.msgpack, each a demo-preset
run's snapshot of world-stage W-S exported with bin/export.py, played greedily to its stage's end on the emulator."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from jax_mario.cli.evaluate import evaluate_main

MODELS = Path(__file__).resolve().parents[2] / "models"
STAGE_AGENTS = sorted(p for p in MODELS.glob("ddqn-*-*.msgpack") if p.stem != "ddqn-1-1")


def test_the_stage_agents_are_shipped_and_models_stay_small():
    assert [p.name for p in STAGE_AGENTS][:1] == ["ddqn-1-2.msgpack"]
    assert sum(p.stat().st_size for p in MODELS.iterdir()) < 60 * 2**20


@pytest.mark.parametrize("model", STAGE_AGENTS, ids=lambda p: p.stem)
def test_a_stage_agent_reaches_its_stages_end_greedily(model, capsys):
    world, stage = map(int, re.fullmatch(r"ddqn-(\d)-(\d)", model.stem).groups())
    config = json.loads(model.with_suffix(".json").read_text())["config"]
    assert (config["world"], config["stage"], config["actions"]) == (world, stage, "paper")
    assert evaluate_main([str(model), "--episodes", "1", "--epsilon", "0", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    (episode,) = result["per_episode"]
    assert (result["world"], result["stage"]) == (world, stage)
    assert result["win_rate"] == 1.0 and episode["flag_get"]
