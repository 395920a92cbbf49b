"""The agent that ships with the project (models/ddqn-1-1.msgpack, issue 37) clears 1-1, and carries its figures.

It is pure RL: the flag preset with ``--target-epsilon 0.05``, seed 0, whose greedy clear at 420,000 agent steps
(results/robust/flag-tepsilon-seed0/clear-0000420000.msgpack) was fine-tuned 600,000 agent steps more at epsilon 0.05
(``--init-params``, run ft-plain-seed0: results/robust/ft-plain-seed0/), whose 600k state was forked at a quarter of
the learning rate for 200,000 more (``--fork ... --lr 0.0000625``, run fork-lr-seed0: results/robust/fork-lr-seed0/),
its last params a greedy clear, exported with bin/export.py and the 1,000-episode figures of docs/evaluation.md's
protocol. The emulator is deterministic, so at epsilon 0 the one episode below is its greedy clear frame for frame;
under sticky actions the draws are seeded, so the README's GIF, a clear under sticky actions, replays from its seed.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from jax_mario.cli.evaluate import evaluate_main
from jax_mario.playback.episodes import wilson_interval

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models" / "ddqn-1-1.msgpack"
CLEAR = ROOT / "results" / "robust" / "fork-lr-seed0" / "clear-0000800000.msgpack"
BEFORE = ROOT / "results" / "robust" / "flag-tepsilon-seed0" / "clear-0000420000.msgpack"  # where the fine-tune began
GIF_SEED = 9  # the README's GIF: evaluate.py MODEL --episodes 1 --epsilon 0.02 --sticky 0.25 --seed 9 --record


def record() -> dict:
    return json.loads(MODEL.with_suffix(".json").read_text())


def test_the_shipped_agent_is_the_lr_forks_800k_clear_with_its_config_and_lineage_beside_it():
    config, model = record()["config"], record()["model"]
    assert (config["world"], config["stage"], config["actions"], record()["preset"]) == (1, 1, "paper", "flag")
    assert (config["target_epsilon"], config["stall_steps"], config["dueling"]) == (0.05, 100, True)
    assert (config["epsilon_start"], config["epsilon_end"], config["train_sticky"]) == (0.05, 0.05, 0.0)
    assert model["params"] == "clear" and model["agent_steps"] == 800_000 and model["chosen_by"]["greedy_flag"] == 1
    # Forked from the fine-tune's 600k checkpoint with the learning rate the one change (a quarter of the paper's).
    forked = record()["forked_from"]
    assert forked["agent_steps"] == 600_000 and forked["changed"]["lr"] == [2.5e-4, 6.25e-5]
    assert config["lr"] == 6.25e-5
    assert MODEL.read_bytes() == CLEAR.read_bytes()  # the run's own file, byte for byte
    # The fine-tune began from the agent shipped before, by its digest.
    assert record()["init_params_sha256"] == hashlib.sha256(BEFORE.read_bytes()).hexdigest()


def test_its_figures_are_the_protocols_final_ones():
    """1,000 episodes each way from the level start at epsilon 0.02, one under sticky actions (p = 0.25), on draw
    seeds no screen used (>= 1000), each with the 95 % Wilson interval of its own count."""
    figures = {f["sticky"]: f for f in record()["model"]["figures"]}
    assert sorted(figures) == [0.0, 0.25]
    for f in figures.values():
        assert (f["episodes"], f["epsilon"], f["world"], f["stage"]) == (1000, 0.02, 1, 1) and f["seed"] >= 1000
        wins = round(f["win_rate"] * f["episodes"])
        assert f["win_rate_ci"] == pytest.approx(list(wilson_interval(wins, f["episodes"])))
    assert figures[0.0]["seed"] != figures[0.25]["seed"]


def test_the_shipped_agent_clears_1_1_greedily_on_the_emulator(capsys):
    assert evaluate_main([str(MODEL), "--episodes", "1", "--epsilon", "0", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    (episode,) = result["per_episode"]
    assert result["win_rate"] == 1.0 and episode["flag_get"]
    assert episode["max_x_pos"] > 3100  # the flagpole stands at x_pos ~3,160


def test_the_readme_gif_is_a_clear_under_sticky_actions_and_replays_from_its_seed(capsys):
    """The GIF's episode: under sticky actions the emulator is stochastic, its draws seeded by --seed; twice the
    same, to the flag."""
    argv = [str(MODEL), "--episodes", "1", "--epsilon", "0.02", "--sticky", "0.25", "--seed", str(GIF_SEED), "--json"]
    results = []
    for _ in range(2):
        assert evaluate_main(argv) == 0
        results.append(json.loads(capsys.readouterr().out))
    assert results[0]["per_episode"] == results[1]["per_episode"]
    assert results[0]["sticky"] == 0.25 and results[0]["per_episode"][0]["flag_get"]


@pytest.mark.parametrize("value", ["1", "-0.1", "1.5"])
def test_a_sticky_probability_outside_0_1_is_one_line_naming_the_range(value, capsys):
    with pytest.raises(SystemExit) as e:
        evaluate_main([str(MODEL), "--sticky", value])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "--sticky" in err and "[0, 1)" in err
