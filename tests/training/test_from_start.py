"""Honest bookkeeping: wins, first flags and death maps count only episodes from the level start.

Hand-written run directories (config.json by rundir.write_config, episodes.csv by hand)
with restarted episodes (frontier restarts) between the from-start ones.
"""

import csv

import numpy as np
import pytest

from jax_mario.analysis import episode_stats
from jax_mario.analysis.diagnostics import death_map
from jax_mario.analysis.plot import figure1
from jax_mario.config import Config
from jax_mario.storage.rundir import CSV_COLUMNS, read_episodes, write_config


def write_run(run_dir, rows, variant="ddqn", columns=CSV_COLUMNS):
    """A run directory with ``rows`` (dicts of some columns; the others 0) as its episodes.csv."""
    run_dir.mkdir(parents=True)
    write_config(run_dir, Config(env="corridor", variant=variant))
    with open(run_dir / "episodes.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for i, r in enumerate(rows):
            w.writerow([r.get(c, i + 1 if c == "episode" else 0) for c in columns])
    return run_dir


# episode, restarted, flag, reward, agent_steps, wall_seconds, end_x_pos
EPISODES = [(1, 0, 0, 10, 100, 1.5, 100), (2, 1, 1, 100, 180, 2.5, 3161), (3, 0, 0, 30, 300, 4.0, 300),
            (4, 1, 0, 50, 350, 5.0, 2000), (5, 0, 1, 20, 520, 7.25, 3161), (6, 0, 0, 40, 600, 8.0, 310)]
KEYS = ("episode", "restarted", "flag_get", "reward", "agent_steps", "wall_seconds", "end_x_pos")


@pytest.fixture
def run(tmp_path):
    return write_run(tmp_path / "run", [dict(zip(KEYS, e)) for e in EPISODES])


def test_the_first_flag_is_the_first_from_the_level_start(run):
    log = read_episodes(run)
    # Episode 2 reached the flag first, but from a restart; episode 5 is the first from the start.
    assert episode_stats.first_flag(log) == {"agent_steps": 520, "episode": 5, "wall_seconds": 7.25}
    assert episode_stats.flag_counts(log) == (1, 1)
    assert episode_stats.from_start(log)["episode"] == [1.0, 3.0, 5.0, 6.0]


def test_no_flag_from_the_start_is_none(tmp_path):
    log = read_episodes(write_run(tmp_path / "r", [{"flag_get": 1, "restarted": 1}, {"flag_get": 0}]))
    assert episode_stats.first_flag(log) is None
    assert episode_stats.flag_counts(log) == (0, 1)


def test_logs_before_restarts_count_every_episode_from_the_start(tmp_path):
    old = [c for c in CSV_COLUMNS if c not in ("start_x_pos", "restarted")]
    log = read_episodes(write_run(tmp_path / "old", [{"flag_get": 0}, {"flag_get": 1, "agent_steps": 42}],
                                  columns=old))
    assert episode_stats.first_flag(log) == {"agent_steps": 42, "episode": 2, "wall_seconds": 0.0}


def test_figure1_leaves_restarted_episodes_out(run, tmp_path):
    curves = figure1([run], tmp_path / "f.png", window=2)["ddqn"]
    # From the start: flags 0, 0, 1, 0 and rewards 10, 30, 20, 40, averaged over the last 2.
    assert curves["episodes"] == 4 and curves["restarted_left_out"] == 2
    np.testing.assert_allclose(curves["win_percent"], [0, 0, 50, 50])
    np.testing.assert_allclose(curves["reward"], [10, 20, 25, 30])
    assert (tmp_path / "f.png").stat().st_size > 0


def test_death_map_counts_from_start_and_restarted_ends_apart(run, tmp_path):
    summary = death_map(run, tmp_path / "d.png")
    assert (summary["episodes"], summary["flags"]) == (4, 1)
    assert (summary["restarted_episodes"], summary["restarted_flags"]) == (2, 1)
    # From the start without the flag: ends at 100, 300 and 310, 32-px bins at 96 and 288.
    assert summary["most_common_end_x"] == [(288, 2), (96, 1)]
