"""bin/plot.py --deaths of evaluate.py results (jax_mario.analysis.loss_map): where fresh episodes were lost."""

import json

import imageio.v3 as iio
import numpy as np

from jax_mario.analysis.loss_map import BIN, loss_counts, loss_map, read_result
from jax_mario.cli.plot import plot_main


def result(tmp_path, name, episodes, sticky=0.0):
    """An evaluate.py --json result by hand: (max_x_pos, flag) a episode."""
    path = tmp_path / f"{name}.json"
    wins = sum(flag for _, flag in episodes)
    path.write_text(json.dumps({
        "policy": "params", "epsilon": 0.02, "episodes": len(episodes), "win_rate": wins / len(episodes),
        "per_episode": [{"reward": 0.0, "max_x_pos": x, "flag_get": flag, "length": 9} for x, flag in episodes],
        "world": 1, "stage": 1, "sticky": sticky}))
    return path


def test_lost_episodes_fall_in_32_px_bins_by_hand(tmp_path):
    fresh = result(tmp_path, "fresh", [(3161, True), (300, False), (310, False), (1437, False), (3161, True)])
    sticky = result(tmp_path, "sticky", [(3161, True), (290, False), (700, False), (705, False), (2480, False)],
                    sticky=0.25)
    edges, counts = loss_counts([read_result(fresh), read_result(sticky)], 2500)
    assert edges[1] - edges[0] == BIN == 32 and edges[-1] >= 2500
    # by hand: 300 and 310 in [288, 320), 1437 in [1408, 1440); 290 in [288, 320), 700 and 705 in [672, 704)
    # and [704, 736), 2480 in [2464, 2496)
    nonzero = [{int(edges[i]): int(c[i]) for i in np.flatnonzero(c)} for c in counts]
    assert nonzero == [{288: 2, 1408: 1}, {288: 1, 672: 1, 704: 1, 2464: 1}]
    out = tmp_path / "map.png"
    summary = loss_map([fresh, sticky], out)
    assert [s["lost"] for s in summary] == [3, 4] and summary[0]["most_lost_at"] == [(288, 2), (1408, 1)]
    assert summary[1]["most_lost_at"][0] == (288, 1)  # ties: the earlier wall first
    assert "sticky 0.25" in summary[1]["label"] and "won 40 %" in summary[0]["label"]
    assert iio.imread(out).shape[0] > 100


def test_plot_deaths_of_results_draws_them_under_the_cached_strip(tmp_path, capsys):
    (tmp_path / ".level-cache").mkdir()
    iio.imwrite(tmp_path / ".level-cache" / "level-1-1.png", np.full((240, 3200, 3), 90, np.uint8))
    a = result(tmp_path, "a", [(300, False), (3161, True)])
    b = result(tmp_path, "b", [(1437, False), (1437, False)], sticky=0.25)
    out = tmp_path / "losses.png"
    assert plot_main(["--deaths", str(a), str(b), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("a: epsilon 0.02, no sticky, won 50 % of 2: lost 1 of 2") and "(288, 1)" in lines[0]
    assert "lost 2 of 2" in lines[1] and "(1408, 2)" in lines[1] and lines[2] == f"wrote {out}"
    assert out.exists()


def test_a_file_that_is_not_a_result_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"win_rate": 0.5}))
    assert plot_main(["--deaths", str(bad), "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert "not an evaluate.py --json result" in err and err.count("\n") == 1
    assert not (tmp_path / "x.png").exists()
