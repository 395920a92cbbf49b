"""The training progress bar counts agent steps to --total-steps, else episodes (issue: ~666,000 hours left)."""

import re

from jax_mario.training.progress_bar import ProgressBar, bar_unit, postfix
from jax_mario.training.state import Progress


def test_the_budget_picks_the_unit():
    assert bar_unit(300_000) == "step" and bar_unit(None) == "ep"


def test_postfix_figures():
    f = postfix(123.4, 7, 900, [10.0, 20.0], [0, 1, 1, 0], 0.25)
    assert f == {"sps": "123", "ep": 7, "steps": 900, "R100": "15", "win100": "50%", "eps": "0.250"}
    # With evaluation during training: the latest one's win rate and greedy max x_pos.
    f = postfix(123.4, 7, 900, [10.0], [0], 0.25, {"win_rate": 0.3, "greedy_max_x": 2471})
    assert f["eval"] == "30%/x2471"


def final_line(err: str) -> str:
    return re.split(r"[\r\n]", err.strip())[-1]


def test_a_step_budget_counts_steps_to_it(capsys):
    p = Progress(steps=1000, episodes=4)
    bar = ProgressBar(300_000, 10**9, p, enabled=True)
    p.steps, p.episodes = 151_000, 5
    bar.update(p, 0.05)
    bar.close()
    line = final_line(capsys.readouterr().err)
    assert "151k/300k" in line and "50%" in line  # half the budget, with a rate and time left in steps
    assert "step/s" in line and "ep=5" in line and "1000000000" not in line


def test_no_step_budget_counts_episodes(capsys):
    p = Progress(steps=0, episodes=0)
    bar = ProgressBar(None, 40, p, enabled=True)
    p.steps, p.episodes = 500, 10
    bar.update(p, 1.0)
    bar.close()
    line = final_line(capsys.readouterr().err)
    assert "10/40" in line and "25%" in line and "ep/s" in line and "steps=500" in line


def test_no_refresh_until_an_episode_ends(capsys):
    p = Progress(steps=0, episodes=0)
    bar = ProgressBar(1000, 10, p, enabled=True)
    p.steps = 500  # inside the first episode
    bar.update(p, 1.0)
    assert bar.bar.n == 0
    p.episodes = 1
    bar.update(p, 1.0)
    assert bar.bar.n == 500
    bar.close()


def test_train_py_shows_agent_steps_of_its_budget(tmp_path, capsys):
    from jax_mario.cli.train import train_main

    assert train_main(["--env", "corridor", "--buffer-size", "300", "--stall-steps", "8", "--total-steps", "120",
                       "--network", "small", "--run-dir", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert re.search(r"\b120/120 \[", err), err[-500:]  # the last refresh of the bar: all 120 steps
