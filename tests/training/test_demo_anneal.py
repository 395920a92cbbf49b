"""Annealing the demonstration from the first greedy clear (--demo-anneal, jax_mario.training.demo_anneal)."""

import json

import numpy as np
import pytest
from runs import resumed_equals_one_go

from jax_mario.cli.train import train_main
from jax_mario.config import Config
from jax_mario.replay.buffer import ReplayBuffer
from jax_mario.replay.demonstration import DemoReplay
from jax_mario.training.build import make_demo_schedule
from jax_mario.training.demo_anneal import (
    AnnealedDemonstration,
    FixedDemonstration,
    anneal_factor,
)


def test_the_schedule_by_hand():
    """f = 1 until the first clear c = 1,000, then linear to 0 over N = 400 steps, 0 after; no clear: 1."""
    got = [anneal_factor(t, 1000, 400) for t in (0, 999, 1000, 1100, 1200, 1399, 1400, 5000)]
    assert got == [1.0, 1.0, 1.0, 0.75, 0.5, pytest.approx(1 / 400), 0.0, 0.0]
    assert anneal_factor(10**6, None, 400) == 1.0


def _replay(share=0.25):
    agent, store = ReplayBuffer(50, (1, 2, 2), 0), ReplayBuffer(10, (1, 2, 2), 1)
    for buffer, n in ((agent, 40), (store, 10)):
        for i in range(n):
            buffer.add(np.full((1, 2, 2), i, np.uint8), i % 3, 1.0, np.full((1, 2, 2), i + 1, np.uint8), False)
    return DemoReplay(agent, store, share)


def test_the_share_and_the_margin_weight_of_a_batch_follow_the_schedule():
    replay, schedule = _replay(), AnnealedDemonstration(0.25, 400)
    for steps, k, weight in ((500, 8, 1.0), (1200, 4, 0.5), (1300, 2, 0.25), (1400, 0, 0.0)):
        schedule.apply(replay, steps, first_clear=1000)
        demo = replay.sample(32).demo
        assert (demo > 0).sum() == k and np.all(demo[32 - k:] == weight) and np.all(demo[:32 - k] == 0)
        replay.update_priorities(np.zeros(32))
    fixed = _replay()
    FixedDemonstration().apply(fixed, 10**6, first_clear=0)
    assert fixed.share == 0.25 and fixed.margin_scale == 1.0
    assert isinstance(make_demo_schedule(Config()), FixedDemonstration)
    built = make_demo_schedule(Config(demo="search", eval_every=100, demo_anneal=400))
    assert isinstance(built, AnnealedDemonstration) and (built.share, built.span) == (0.25, 400)


CORRIDOR = ["--env", "corridor", "--demo", "search", "--demo-pretrain", "200", "--eval-every", "40",
            "--eval-episodes", "1", "--demo-anneal", "200", "--learning-starts", "32"]


def test_an_annealed_run_resumes_exactly_and_keeps_its_first_clear(tmp_path):
    rows = resumed_equals_one_go(tmp_path, CORRIDOR, total=400)
    assert rows
    evaluations = (tmp_path / "one" / "evaluations.csv").read_text().splitlines()
    header, *lines = evaluations
    flags = [int(line.split(",")[header.split(",").index("greedy_flag")]) for line in lines]
    assert any(flags), "the pre-trained corridor agent should clear greedily, so that the anneal begins"
    latest = (tmp_path / "split" / "checkpoint" / "latest").read_text()
    progress = json.loads((tmp_path / "split" / "checkpoint" / latest / "progress.json").read_text())
    first = 40 * (flags.index(1) + 1)
    assert progress["progress"]["evaluations"]["first_clear"] == first


@pytest.mark.parametrize("flags, message", [
    (["--demo-anneal", "-5"], "invalid --demo-anneal: must be >= 0"),
    (["--demo-anneal", "100"], "invalid --demo-anneal: anneals from the first greedy clear of an evaluation"),
    (["--demo-anneal", "100", "--demo", "search"], "give --demo and --eval-every too"),
])
def test_bad_anneals_are_refused_in_one_line(tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as e:
        train_main([*flags, "--env", "corridor", "--run-dir", str(tmp_path / "x")])
    assert e.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
