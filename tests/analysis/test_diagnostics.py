"""Diagnostics on real runs: the death map, training curves, the policy trace, the level strip."""

import csv

import imageio.v3 as iio
import numpy as np
import pytest

from jax_mario.analysis import diagnostics
from jax_mario.analysis.levelmap import level_strip
from jax_mario.cli.evaluate import evaluate_main
from jax_mario.cli.plot import plot_main
from jax_mario.cli.train import train_main


@pytest.fixture(scope="module")
def corridor_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("corridor") / "run"
    assert train_main(["--env", "corridor", "--total-steps", "300", "--buffer-size", "500", "--learning-starts",
                       "100", "--run-dir", str(d), "--no-progress", "--train-every", "2", "--network", "small"]) == 0
    return d


def test_death_map_counts_where_episodes_end(corridor_run, tmp_path):
    out = tmp_path / "deaths.png"
    with open(corridor_run / "episodes.csv", newline="") as f:
        ends = [int(r["end_x_pos"]) for r in csv.DictReader(f)]
    summary = diagnostics.death_map(corridor_run, out, strip=None)
    assert summary["episodes"] == len(ends)
    # the corridor ends in cell 0 (bait) or 5 (goal), both in the first 32-px bin
    assert sum(n for _, n in summary["most_common_end_x"]) == len(ends) - summary["flags"]
    assert iio.imread(out).std() > 5
    assert plot_main(["--deaths", str(corridor_run), "-o", str(tmp_path / "d2.png")]) == 0


def test_death_map_until_counts_the_episodes_ended_by_then(corridor_run, tmp_path, capsys):
    with open(corridor_run / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    by_150 = [r for r in rows if int(r["agent_steps"]) <= 150]
    assert 0 < len(by_150) < len(rows)
    summary = diagnostics.death_map(corridor_run, tmp_path / "d.png", until=150)
    assert summary["episodes"] == len(by_150) and summary["flags"] == sum(r["flag_get"] == "1" for r in by_150)
    assert plot_main(["--deaths", str(corridor_run), "--until", "150", "-o", str(tmp_path / "d3.png")]) == 0
    assert f"{len(by_150)} episodes from the level start" in capsys.readouterr().out
    for argv in (["--trace", "--until", "150"], ["--deaths", "--until", "0"]):
        with pytest.raises(SystemExit) as e:
            plot_main([str(corridor_run), *argv])
        assert e.value.code == 2


def test_training_curves(corridor_run, tmp_path, capsys):
    out = tmp_path / "curves.png"
    assert plot_main(["--curves", str(corridor_run), "-o", str(out), "--window", "5"]) == 0
    image = iio.imread(out)
    assert image.shape[0] > 500 and image.std() > 5
    assert "last moving averages: mean_loss " in capsys.readouterr().out
    last = diagnostics.training_curves(corridor_run, tmp_path / "c2.png", window=5)
    with open(corridor_run / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for column in ("mean_loss", "mean_abs_td", "mean_q", "max_x_pos", "epsilon"):
        # each panel ends at the mean of its column's last 5 finite values (the loss is NaN before
        # the first update, so its average skips those episodes)
        values = [float(r[column]) for r in rows if np.isfinite(float(r[column]))]
        assert last[column] == pytest.approx(np.mean(values[-5:]))
    assert len([r for r in rows if np.isfinite(float(r["mean_loss"]))]) >= 5


def test_policy_trace(corridor_run, tmp_path, capsys):
    trace = tmp_path / "trace.csv"
    assert evaluate_main([str(corridor_run), "--episodes", "2", "--epsilon", "0.5", "--trace", str(trace)]) == 0
    with open(trace, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[:5] == ["episode", "step", "x_pos", "action", "explored"]
    assert {"q_left", "q_right"} <= set(rows[0])
    greedy = [r for r in rows if r["explored"] == "0"]
    # a step is off-greedy exactly when its action is not the argmax of its Q-values
    assert all(int(r["action"]) == int(np.argmax([float(r["q_left"]), float(r["q_right"])])) for r in greedy)
    out = tmp_path / "trace.png"
    assert plot_main(["--trace", str(trace), "-o", str(out)]) == 0
    assert "share of actions" in capsys.readouterr().out


def test_level_strip_pastes_screens_at_the_camera():
    strip = level_strip(1, 1, max_depth=3)
    assert strip.shape[0] == 240 and strip.shape[1] > 256 + 32  # it scrolled
    assert strip.dtype == np.uint8 and (strip.reshape(-1, 3).std(0) > 10).all()
    # 1-1 starts under a blue sky: the strip's top rows are mostly one colour
    top = strip[20:40].reshape(-1, 3)
    values, counts = np.unique(top, axis=0, return_counts=True)
    assert counts.max() > 0.8 * len(top)
