"""bin/compare.py: scores from the level start only, IQM, bootstrap CI, probability of improvement."""

import json

import numpy as np
import pytest

from jax_mario.analysis import compare_figure, curves, episode_stats
from jax_mario.cli.compare import main as compare_main
from jax_mario.config import Config
from jax_mario.experiments import compare
from jax_mario.presets import apply_preset
from jax_mario.storage import rundir


def make_run(path, rows, variant="ddqn", seed=0, preset=None, total_steps=None):
    """A run dir with config.json and episodes.csv; rows: (agent_steps, reward, max_x, flag, restarted)."""
    path.mkdir(parents=True)
    rundir.write_config(path, Config(variant=variant, seed=seed, env="corridor", total_steps=total_steps),
                        preset=preset)
    log = rundir.episode_log(path)
    for i, (steps, reward, max_x, flag, restarted) in enumerate(rows, 1):
        row = dict.fromkeys(rundir.CSV_COLUMNS, 0)
        row.update(episode=i, agent_steps=steps, reward=reward, max_x_pos=max_x, flag_get=flag, restarted=restarted)
        log.write(row)
    log.close()
    return path


def wins_run(path, flags, **kw):
    """A run whose from-start episodes end every 100 agent steps with these flags."""
    return make_run(path, [(100 * (i + 1), 10 * f, 100 + 3000 * f, f, 0) for i, f in enumerate(flags)], **kw)


# (flag, max_x, restarted): the restarted rows win far into the level and must not count.
MIXED = [(1, 100, 0), (0, 200, 0), (1, 3000, 1), (1, 300, 0), (0, 400, 0), (1, 3100, 1), (0, 500, 0)]


def mixed_run(path, **kw):
    return make_run(path, [(100 * i, 0, x, f, r) for i, (f, x, r) in enumerate(MIXED, 1)], **kw)


def run_main(capsys, *argv):
    code = compare_main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_win_rate_and_max_x_over_last_window_from_start(tmp_path):
    episodes = rundir.read_episodes(mixed_run(tmp_path / "r"))
    # From the start: flags 1, 0, 1, 0, 0 and max_x 100..500; the last 3 are episodes 4, 5, 7.
    assert compare.run_score(episodes, "win_rate", 3) == (pytest.approx(1 / 3), False)
    assert compare.run_score(episodes, "max_x", 3) == (pytest.approx(400.0), False)
    assert compare.run_score(episodes, "win_rate", 100) == (pytest.approx(0.4), False)
    assert compare.run_score(episodes, "max_x", 100) == (pytest.approx(300.0), False)


def test_by_steps_means_the_from_start_episodes_ending_in_each_window(tmp_path):
    episodes = rundir.read_episodes(mixed_run(tmp_path / "r"))
    # From the start, ending at steps 100, 200, 400, 500, 700 with max_x 100..500, flags 1, 0, 1, 0, 0;
    # the restarted ones end at 300 and 600.
    np.testing.assert_allclose(episode_stats.by_steps(episodes, 200), [150, 300, 400, 500])
    np.testing.assert_allclose(episode_stats.by_steps(episodes, 200, "flag_get"), [0.5, 1, 0, 0])
    np.testing.assert_allclose(episode_stats.by_steps(episodes, 100), [100, 200, np.nan, 300, 400, np.nan, 500])
    np.testing.assert_allclose(episode_stats.by_steps(episodes, 1000), [300])


def test_every_prints_each_groups_mean_per_window_up_to_its_shortest_run(tmp_path, capsys):
    mixed_run(tmp_path / "exp" / "a", seed=0)
    make_run(tmp_path / "exp" / "b", [(150, 0, 700, 0, 0), (450, 0, 900, 0, 0)], seed=1)
    code, out, _ = run_main(capsys, tmp_path / "exp", "--metric", "max_x", "--every", "200", "--json")
    # a: 150, 300, 400, 500 per window; b: 700, NaN, 900, three windows: the mean over the runs a window
    # has, up to b's last
    assert code == 0 and json.loads(out)["windows"] == {"every": 200, "groups": {"ddqn": [425, 300, 650]}}
    code, out, _ = run_main(capsys, tmp_path / "exp", "--metric", "max_x", "--every", "200")
    assert "| group | to 200 | to 400 | to 600 |" in out and "| ddqn | 425.0 | 300.0 | 650.0 |" in out
    code, out, _ = run_main(capsys, tmp_path / "exp" / "b", "--metric", "max_x", "--every", "200", "--json")
    assert json.loads(out)["windows"]["groups"] == {"ddqn": [700, None, 900]}  # strict JSON: no NaN


def test_passed_is_the_share_of_the_last_from_start_episodes_past_each_x(tmp_path, capsys):
    episodes = rundir.read_episodes(mixed_run(tmp_path / "r"))
    # From the start, max_x 100, 200, 300, 400, 500 (the restarted 3000 and 3100 do not count).
    np.testing.assert_allclose(episode_stats.passed(episodes, [0, 250, 500], 100), [1, 0.6, 0])
    np.testing.assert_allclose(episode_stats.passed(episodes, [0, 250, 450], 2), [1, 1, 0.5])
    code, out, _ = run_main(capsys, tmp_path / "r", "--passed", "250,450", "--window", "3", "--json")
    assert code == 0 and json.loads(out)["passed"] == {"window": 3, "x_pos": [250, 450],
                                                       "groups": {"ddqn": [1.0, pytest.approx(1 / 3)]}}
    code, out, _ = run_main(capsys, tmp_path / "r", "--passed", "250,450", "--window", "3")
    assert "| group | past 250 | past 450 |" in out and "| ddqn | 1.00 | 0.33 |" in out


def test_json_has_exact_keys_and_scores(tmp_path, capsys):
    code, out, _ = run_main(capsys, mixed_run(tmp_path / "r"), "--json", "--window", "3")
    assert code == 0
    report = json.loads(out)
    assert set(report) == {"metric", "window", "groups", "improvement"}
    assert (report["metric"], report["window"], report["improvement"]) == ("win_rate", 3, {})
    group = report["groups"]["ddqn"]
    assert set(group) == {"runs", "scores", "mean", "iqm", "ci", "censored"}
    assert group["runs"] == 1 and group["censored"] == 0
    assert group["scores"] == pytest.approx([1 / 3])
    assert group["ci"] == [group["iqm"], group["iqm"]]  # one run: degenerate


def test_run_without_from_start_episodes_is_an_error(tmp_path, capsys):
    run = make_run(tmp_path / "only-restarts", [(100, 0, 3000, 1, 1), (200, 0, 3000, 1, 1)])
    code, out, err = run_main(capsys, run)
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and "only-restarts" in err and "level start" in err


def evaluated_run(path, variant, win_rate, mean_max_x, epsilon=0.02):
    run = wins_run(path, [0], variant=variant)
    rundir.save_evaluation(run, {"epsilon": epsilon, "win_rate": win_rate, "mean_max_x_pos": mean_max_x})
    return run


def test_eval_metrics_score_the_saved_evaluation_not_the_training_episodes(tmp_path, capsys):
    for seed, (win, x) in enumerate([(0.1, 800.0), (0.5, 2000.0), (0.3, 1200.0), (0.9, 3000.0)]):
        evaluated_run(tmp_path / "exp" / f"ddqn-seed{seed}", "ddqn", win, x)
    evaluated_run(tmp_path / "exp" / "dqn-seed0", "dqn", 0.0, 700.0)
    code, out, _ = run_main(capsys, tmp_path / "exp", "--metric", "eval_win_rate", "--json")
    report = json.loads(out)
    assert code == 0 and report["epsilon"] == 0.02
    ddqn = report["groups"]["ddqn"]
    # Sorted by run name: seeds 0-3. IQM of four = mean of the middle two (0.3, 0.5).
    assert ddqn["scores"] == [0.1, 0.5, 0.3, 0.9] and ddqn["iqm"] == pytest.approx(0.4)
    assert report["improvement"]["ddqn>dqn"] == 1.0
    code, out, _ = run_main(capsys, tmp_path / "exp", "--metric", "eval_max_x")
    assert code == 0 and "| ddqn | 4 | 1750.0 | 1600.0 |" in out and "epsilon 0.02" in out


def test_a_missing_evaluation_is_one_line_naming_the_command(tmp_path, capsys):
    run = evaluated_run(tmp_path / "ddqn-seed0", "ddqn", 0.5, 2000.0, epsilon=0.0)
    code, out, err = run_main(capsys, run, "--metric", "eval_win_rate")
    assert code == 1 and err.count("\n") == 1
    assert "has epsilon 0)" in err and f"bin/evaluate.py {run} --episodes 20 --epsilon 0.02 --save" in err
    code, out, _ = run_main(capsys, run, "--metric", "eval_win_rate", "--eval-epsilon", "0", "--json")
    assert code == 0 and json.loads(out)["groups"]["ddqn"]["scores"] == [0.5]


def test_iqm_of_symmetric_scores_and_ci():
    report = compare.summarize({"a": [(float(s), False) for s in range(8)]}, "max_x", 100, resamples=2000)
    g = report["groups"]["a"]
    assert g["iqm"] == pytest.approx(3.5) and g["mean"] == pytest.approx(3.5)  # mean of 2, 3, 4, 5
    lo, hi = g["ci"]
    assert 0 <= lo <= g["iqm"] <= hi <= 7 and lo < hi


def test_iqm_of_skewed_scores():
    scores = [0, 0, 1, 2, 3, 10, 20, 100]
    assert compare.iqm(scores) == pytest.approx(4.0)  # mean of 1, 2, 3, 10
    lo, hi = compare.iqm_ci(scores, resamples=2000, seed=3)
    assert 0 <= lo <= 4.0 <= hi <= 100
    assert compare.iqm_ci(scores, resamples=2000, seed=3) == (lo, hi)


def test_degenerate_ci_without_bootstrap():
    assert compare.iqm_ci([0.25]) == (0.25, 0.25)
    assert compare.iqm_ci([0.5, 0.5, 0.5]) == (0.5, 0.5)


def test_same_seed_same_json(tmp_path, capsys):
    for i, flags in enumerate([[1, 0, 0, 0], [1, 1, 0, 0], [1, 1, 1, 0], [0, 0, 0, 0]]):
        wins_run(tmp_path / f"ddqn-seed{i}", flags, seed=i)
    args = (tmp_path, "--json", "--resamples", "500", "--seed", "7")
    first, second = run_main(capsys, *args)[1], run_main(capsys, *args)[1]
    assert first == second
    g = json.loads(first)["groups"]["ddqn"]
    assert g["scores"] == [0.25, 0.5, 0.75, 0.0]  # sorted by run dir name
    assert g["iqm"] == pytest.approx(0.375) and g["ci"][0] <= 0.375 <= g["ci"][1]


@pytest.mark.parametrize("x, y, expected", [
    ([1, 2, 3], [1, 2, 3], 0.5),
    ([0.5, 0.6], [0.1, 0.2, 0.3], 1.0),
    ([0.1, 0.2, 0.3], [0.5, 0.6], 0.0),
    ([1, 3], [2, 2], 0.5),        # 1 < 2 twice, 3 > 2 twice
    ([1, 3, 3], [2], 2 / 3),
    ([1, 2], [2], 0.25),           # 1 < 2 counts 0, 2 = 2 a half: 0.5 / 2
])
def test_probability_of_improvement(x, y, expected):
    assert compare.improvement(x, y) == pytest.approx(expected)


def test_probability_of_improvement_lower_is_better():
    assert compare.improvement([1, 3, 3], [2], lower_is_better=True) == pytest.approx(1 / 3)
    assert compare.improvement([100], [200, 300], lower_is_better=True) == pytest.approx(1.0)


def test_first_flag_censored_run(tmp_path, capsys):
    exp = tmp_path / "exp"
    make_run(exp / "ddqn-seed0", [(100, 0, 50, 0, 0), (300, 0, 3000, 1, 0), (500, 0, 3000, 1, 0)], seed=0)
    make_run(exp / "ddqn-seed1", [(200, 0, 50, 0, 0), (400, 0, 60, 0, 0), (700, 0, 3000, 1, 0)], seed=1)
    # No flag from the start, a restarted flag at 200: censored at its last row, 900 agent steps.
    make_run(exp / "dqn-seed0", [(100, 0, 50, 0, 0), (200, 0, 3000, 1, 1), (900, 0, 70, 0, 0)], variant="dqn")
    make_run(exp / "dqn-seed1", [(150, 0, 50, 0, 0), (600, 0, 3000, 1, 0)], variant="dqn", seed=1)
    code, out, _ = run_main(capsys, exp, "--metric", "first_flag", "--json", "--resamples", "500")
    assert code == 0
    report = json.loads(out)
    ddqn, dqn = report["groups"]["ddqn"], report["groups"]["dqn"]
    assert ddqn["scores"] == [300, 700] and ddqn["censored"] == 0
    assert dqn["scores"] == [900, 600] and dqn["censored"] == 1
    # Fewer steps is better: ddqn's 300 beats both, 700 beats 900 only -> 3/4.
    assert report["improvement"] == {"ddqn>dqn": pytest.approx(0.75), "dqn>ddqn": pytest.approx(0.25)}
    code, out, _ = run_main(capsys, exp, "--metric", "first_flag", "--resamples", "500")
    assert "censored |" in out and "| dqn | 2 | 750 | 750 | [600, 900] | 1 | 900, 600 |" in out


def test_runs_of_one_budget_without_a_flag_are_censored_at_it_and_tie(tmp_path, capsys):
    """Their last episodes ended at 950 and 990 of 1,000 agent steps: both count 1,000."""
    make_run(tmp_path / "dqn-seed0", [(500, 0, 50, 0, 0), (950, 0, 60, 0, 0)], variant="dqn", total_steps=1000)
    make_run(tmp_path / "ddqn-seed0", [(400, 0, 50, 0, 0), (990, 0, 70, 0, 0)], total_steps=1000)
    code, out, _ = run_main(capsys, tmp_path, "--metric", "first_flag", "--json", "--resamples", "100")
    report = json.loads(out)
    assert code == 0 and [report["groups"][g]["scores"] for g in ("ddqn", "dqn")] == [[1000], [1000]]
    assert report["improvement"] == {"ddqn>dqn": 0.5, "dqn>ddqn": 0.5}
    # A run continued past the budget its config.json names is censored at its last row, not at that budget.
    make_run(tmp_path / "dqn-seed1", [(500, 0, 50, 0, 0), (1700, 0, 60, 0, 0)], variant="dqn", seed=1,
             total_steps=1000)
    report = json.loads(run_main(capsys, tmp_path, "--metric", "first_flag", "--json", "--resamples", "100")[1])
    assert report["groups"]["dqn"]["scores"] == [1000, 1700]


def test_experiment_dir_grouped_by_variant_and_seed(tmp_path, capsys):
    exp = tmp_path / "exp"
    wins_run(exp / "ddqn-seed0", [1, 1, 1, 1], seed=0)
    wins_run(exp / "ddqn-seed1", [1, 1, 0, 0], seed=1)
    wins_run(exp / "dqn-seed0", [0, 0, 0, 0], variant="dqn", seed=0)
    wins_run(exp / "dqn-seed1", [1, 0, 0, 0], variant="dqn", seed=1)
    (exp / ".level-cache").mkdir()
    (exp / "notes").mkdir()
    code, out, _ = run_main(capsys, exp, "--resamples", "500")
    assert code == 0
    assert "win_rate over the last 100 training episodes; episodes from the level start only" in out
    assert "| ddqn | 2 | 0.750 |" in out and "| dqn | 2 | 0.125 |" in out
    assert "P(ddqn > dqn) = 1.00" in out and "P(dqn > ddqn) = 0.00" in out
    report = json.loads(run_main(capsys, exp, "--group-by", "seed", "--json", "--resamples", "500")[1])
    assert report["groups"]["0"]["scores"] == [1.0, 0.0] and report["groups"]["1"]["scores"] == [0.5, 0.25]
    assert report["improvement"] == {"0>1": 0.5, "1>0": 0.5}


def test_group_by_preset_and_run_dirs_given_directly(tmp_path, capsys):
    a = wins_run(tmp_path / "a", [1, 0], preset="fast")
    b = wins_run(tmp_path / "b", [0, 0])
    report = json.loads(run_main(capsys, a, b, a, "--group-by", "preset", "--metric", "max_x", "--json")[1])
    assert {k: g["scores"] for k, g in report["groups"].items()} == {"no preset": [100.0], "fast": [1600.0]}


def test_caption_wraps_the_shared_settings_at_commas():
    settings = ", ".join(f"setting_{i}={i}" for i in range(30))
    head, *lines = compare_figure.caption(300, settings, width=60).split("\n")
    assert head.startswith("Mean over runs") and "window 300" in head
    assert len(lines) > 1 and all(len(line) <= 60 for line in lines)
    assert " ".join(lines) == settings
    assert compare_figure.caption(300, "") == head


def test_band_of_one_and_two_runs():
    one = [(np.array([100.0, 200.0]), np.array([1.0, 3.0]), np.array([0.0, 50.0]))]
    grid, [(mean, lo, hi), _] = curves.band(one, resamples=100)
    assert grid[0] == 100 and grid[-1] == 200 and np.array_equal(mean, lo) and np.array_equal(mean, hi)
    assert mean[-1] == pytest.approx(3.0)
    two = one + [(np.array([100.0, 150.0, 300.0]), np.array([3.0, 5.0, 9.0]), np.array([0.0, 0.0, 100.0]))]
    grid, [(mean, lo, hi), _] = curves.band(two, resamples=200)
    assert grid[-1] == 200  # up to the shortest run
    assert mean[0] == pytest.approx(2.0) and mean[-1] == pytest.approx((3.0 + 5.0 + 4 / 3) / 2)
    assert np.all(lo <= mean + 1e-9) and np.all(mean <= hi + 1e-9)


def test_plot_writes_png(tmp_path, capsys):
    exp = tmp_path / "exp"
    wins_run(exp / "ddqn-seed0", [0, 1, 1, 1], seed=0)
    wins_run(exp / "ddqn-seed1", [0, 0, 1, 1], seed=1)
    mixed_run(exp / "dqn-seed0", variant="dqn")
    out = tmp_path / "fig.png"
    assert run_main(capsys, exp, "--plot", out, "--window", "2", "--resamples", "200")[0] == 0
    assert out.stat().st_size > 0 and out.read_bytes()[:4] == b"\x89PNG"


def test_the_figure_names_the_settings_its_runs_share(tmp_path):
    a = make_run(tmp_path / "ddqn-seed0", [(100, 0, 50, 0, 0)], total_steps=1000)
    b = make_run(tmp_path / "dqn-seed1", [(100, 0, 50, 0, 0)], variant="dqn", seed=1, total_steps=1000)
    assert compare_figure.shared_settings([a, b], "variant") == "env=corridor, total_steps=1000"
    assert compare_figure.shared_settings([a, b], "env") == "total_steps=1000"
    # A preset run: its preset's values are not repeated, only what differs from them.
    c = make_run(tmp_path / "dqn-seed2", [(100, 0, 50, 0, 0)], variant="dqn", seed=2)
    rundir.write_config(c, Config(**apply_preset("flag", {"n_step": 5}), variant="dqn", seed=2, env="corridor"),
                        preset="flag")
    assert compare_figure.shared_settings([c], "variant") == "preset flag, env=corridor, n_step=5"
    assert compare_figure.shared_settings([a, c], "variant") == "env=corridor"


@pytest.mark.parametrize("argv", [
    ["--group-by", "colour"], ["--window", "0"], ["--resamples", "0"], ["--metric", "reward"],
    ["--plot", "out.txt"], ["MISSING"], ["EMPTY"], ["--every", "0"], ["--metric", "first_flag", "--every", "10"],
    ["--passed", "720,300"], ["--passed", "a"], ["--passed", "-5"], ["--passed", ""], ["--last", "0"],
    ["--until", "0"], ["--until", "100", "--metric", "eval_win_rate"],
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, argv):
    run = wins_run(tmp_path / "run", [1])
    (tmp_path / "EMPTY").mkdir()
    argv = [str(tmp_path / a) if a in ("MISSING", "EMPTY") else a for a in argv]
    with pytest.raises(SystemExit) as e:
        compare_main([str(run)] + argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "error" in err
    if "colour" in argv:
        assert "variant" in err and "preset" in err


def test_broken_config_exits_1_with_one_line(tmp_path, capsys):
    run = wins_run(tmp_path / "run", [1])
    (run / "config.json").write_text("{not json")
    code, out, err = run_main(capsys, run)
    assert code == 1 and err.count("\n") == 1 and "config.json" in err


def evals_run(path, rows, variant="ddqn", seed=0, total_steps=1000):
    """A run with one training episode and an evaluations.csv of ``rows``: (agent_steps, greedy_flag, win_rate,
    mean_max_x)."""
    make_run(path, [(10, 0, 50, 0, 0)], variant=variant, seed=seed, total_steps=total_steps)
    log = rundir.CsvLog(path / "evaluations.csv", rundir.EVAL_COLUMNS)
    for steps, flag, win, x in rows:
        log.write({"agent_steps": steps, "episodes": steps // 10, "wall_seconds": steps / 10, "greedy_flag": flag,
                   "greedy_max_x": 3161 if flag else 1000, "win_rate": win, "mean_max_x": x, "best_max_x": x,
                   "eval_seconds": 1.0})
    log.close()
    return path


def test_evals_metrics_read_the_last_evaluations_during_training(tmp_path, capsys):
    exp = tmp_path / "exp"
    evals_run(exp / "ddqn-seed0", [(100, 0, 0.0, 500), (200, 1, 0.2, 900), (300, 0, 0.4, 1300), (400, 1, 0.6, 2000)])
    evals_run(exp / "ddqn-seed1", [(100, 0, 0.1, 700), (200, 0, 0.1, 800)], seed=1)
    evals_run(exp / "dqn-seed0", [(100, 0, 0.0, 400), (200, 0, 0.0, 450)], variant="dqn")
    report = json.loads(run_main(capsys, exp, "--metric", "evals_win_rate", "--last", "3", "--json")[1])
    assert report["last"] == 3
    assert report["groups"]["ddqn"]["scores"] == [pytest.approx(0.4), pytest.approx(0.1)]  # (0.2+0.4+0.6)/3; both
    assert report["improvement"]["ddqn>dqn"] == 1.0
    code, out, _ = run_main(capsys, exp, "--metric", "evals_max_x")  # the last 5, all: (1175 + 750) / 2
    assert code == 0 and "| ddqn | 2 | 962.5 | 962.5 |" in out and "last 5 evaluations" in out
    # The first greedy clear: at 200 in seed 0; none in the others, censored at their budget (1,000).
    report = json.loads(run_main(capsys, exp, "--metric", "first_greedy_clear", "--json", "--resamples", "100")[1])
    assert report["groups"]["ddqn"]["scores"] == [200, 1000] and report["groups"]["ddqn"]["censored"] == 1
    assert report["groups"]["dqn"]["scores"] == [1000] and report["groups"]["dqn"]["censored"] == 1
    assert report["improvement"] == {"ddqn>dqn": 0.75, "dqn>ddqn": 0.25}  # fewer steps is better; 1,000 ties


def test_evals_metrics_of_a_run_without_evaluations_are_one_line(tmp_path, capsys):
    run = wins_run(tmp_path / "run", [1])
    code, _, err = run_main(capsys, run, "--metric", "evals_win_rate")
    assert code == 1 and err.count("\n") == 1 and "--eval-every" in err


def test_plot_evals_draws_the_mean_of_runs(tmp_path, capsys):
    from jax_mario.analysis.plot import evaluation_curves
    from jax_mario.cli.plot import plot_main

    a = evals_run(tmp_path / "a", [(100, 0, 0.0, 500), (200, 1, 0.5, 1000)])
    b = evals_run(tmp_path / "b", [(100, 0, 0.2, 700), (200, 0, 0.1, 800)], seed=1)
    curves = evaluation_curves([a, b], tmp_path / "e.png", resamples=200)
    c = curves["ddqn"]
    assert c["runs"] == 2 and list(c["greedy_clears"]) == [200]
    assert c["win_percent"][0] == pytest.approx(10) and c["win_percent"][-1] == pytest.approx(30)
    assert c["mean_max_x"][0] == pytest.approx(600) and c["mean_max_x"][-1] == pytest.approx(900)
    assert plot_main([str(a), str(b), "--evals", "-o", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").stat().st_size > 10_000 and "1 greedy clear(s)" in capsys.readouterr().out


def test_until_scores_longer_runs_as_if_they_had_stopped_there(tmp_path, capsys):
    exp = tmp_path / "exp"
    evals_run(exp / "ddqn-seed0", [(100, 0, 0.0, 500), (200, 0, 0.2, 900), (300, 1, 0.4, 1300), (400, 1, 0.6, 2000)])
    evals_run(exp / "ddqn-seed1", [(100, 0, 0.1, 700), (200, 1, 0.3, 800)], seed=1, total_steps=200)
    report = json.loads(run_main(capsys, exp, "--metric", "evals_win_rate", "--until", "250", "--json")[1])
    assert report["groups"]["ddqn"]["scores"] == [pytest.approx(0.1), pytest.approx(0.2)]  # (0 + .2) / 2, (.1 + .3) / 2
    # Seed 0's first clear (300) is past 250: censored at 250, not at its budget of 1,000; seed 1's at 200 counts.
    report = json.loads(run_main(capsys, exp, "--metric", "first_greedy_clear", "--until", "250", "--json",
                                 "--resamples", "100")[1])
    assert report["groups"]["ddqn"]["scores"] == [250, 200] and report["groups"]["ddqn"]["censored"] == 1
    # The training episodes too: from-start flags at 300 and 400 of a run read to 250 are not there.
    run = wins_run(tmp_path / "wins", [0, 0, 1, 1])
    assert json.loads(run_main(capsys, run, "--until", "250", "--json")[1])["groups"]["ddqn"]["scores"] == [0.0]
    assert json.loads(run_main(capsys, run, "--json")[1])["groups"]["ddqn"]["scores"] == [0.5]
    assert "the runs read to agent step 250" in run_main(capsys, exp, "--metric", "evals_max_x", "--until", "250")[1]
    code, _, err = run_main(capsys, exp, "--metric", "evals_max_x", "--until", "50")
    assert code == 1 and err.count("\n") == 1 and "by agent step 50" in err


def test_plot_until_draws_the_evaluations_and_episodes_logged_by_then(tmp_path, capsys):
    from jax_mario.analysis.plot import evaluation_curves, figure1
    from jax_mario.cli.plot import plot_main

    a = evals_run(tmp_path / "a", [(100, 0, 0.0, 500), (200, 1, 0.5, 1000), (300, 1, 0.9, 3000)])
    c = evaluation_curves([a], tmp_path / "e.png", resamples=200, until=200)["ddqn"]
    assert (c["agent_steps"][0], c["agent_steps"][-1]) == (100, 200) and list(c["greedy_clears"]) == [200]
    assert c["win_percent"][-1] == pytest.approx(50) and c["mean_max_x"][-1] == pytest.approx(1000)
    run = wins_run(tmp_path / "wins", [0, 1, 1, 1])
    assert figure1([run], tmp_path / "f.png", window=1, until=200)["ddqn"]["win_percent"].tolist() == [0, 100]
    assert plot_main([str(a), "--evals", "--until", "200", "-o", str(tmp_path / "g.png")]) == 0
    assert "to 200 agent steps" in capsys.readouterr().out
