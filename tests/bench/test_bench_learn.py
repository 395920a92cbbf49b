"""bench.py learn: --seeds, and runs that span sessions (continued, skipped, or refused).

On the corridor with small settings: a few hundred agent steps a call.
"""

import csv
import json
import shutil
from pathlib import Path

import pytest
from runs import rows

from jax_mario.bench.learn_report import print_learn
from jax_mario.bench.learning import demo_figures
from jax_mario.bench.runs import parse_seeds
from jax_mario.cli.bench import main as bench_main
from jax_mario.cli.compare import main as compare_main
from jax_mario.config import Config
from jax_mario.demo.cache import cache_path, read_demo
from jax_mario.training.build import demo_cache

DEMO_1_1 = Path(__file__).resolve().parents[1] / "data" / "demo-1-1-paper-skip4-paper.json"
TINY = ["learn", "--env", "corridor", "--network", "small", "--seeds", "0", "--fresh-episodes", "2",
        "--buffer-size", "300", "--learning-starts", "60", "--no-progress", "--json"]


def bench(capsys, root, *flags) -> tuple[int, dict | None, str]:
    code = bench_main([*TINY, "--run-root", str(root), *flags])
    out, err = capsys.readouterr()
    return code, json.loads(out) if code == 0 else None, err


@pytest.mark.parametrize("text, seeds", [("0", [0]), ("0,1,2", [0, 1, 2]), (" 3, 1", [3, 1])])
def test_seeds_parse(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "0,,1", "-1", "a", "1.5", "0,1,0"])
def test_bad_seeds_exit_2(text, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        bench_main(["learn", "--seeds", text, "--run-root", str(tmp_path)])
    assert e.value.code == 2
    assert "--seeds" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_run_is_trained_then_skipped_then_continued_and_another_config_refused(capsys, tmp_path):
    code, first, _ = bench(capsys, tmp_path, "--total-steps", "120")
    assert code == 0
    (seed,) = first["seeds"]
    run_dir = tmp_path / "learn-seed0"
    assert seed["run_dir"] == str(run_dir) and (seed["status"], seed["agent_steps"]) == ("new", 120)
    assert json.loads((run_dir / "config.json").read_text())["preset"] is None
    log = (run_dir / "episodes.csv").read_bytes()
    assert seed["train_flags_from_start"] == sum(r["flag_get"] == "1" for r in rows(run_dir))
    assert seed["train_flags_restarted"] == 0
    assert {"win_rate", "mean_max_x_pos", "max_max_x_pos"} <= set(seed["eval"])
    assert seed["ratio"] == pytest.approx(seed["eval"]["mean_max_x_pos"] / seed["random"]["mean_max_x_pos"])
    # Both evaluations are kept in the run directory, as evaluate.py --save keeps them, for bin/compare.py.
    saved = json.loads((run_dir / "evaluate.json").read_text())
    assert set(saved) == {"epsilon 0.02", "epsilon 0"}
    assert {k: saved["epsilon 0.02"][k] for k in seed["eval"]} == seed["eval"]
    assert saved["epsilon 0"]["max_max_x_pos"] == seed["greedy"]["max_x_pos"]
    assert saved["epsilon 0"]["per_episode"][0]["flag_get"] == seed["greedy"]["flag"]
    assert (saved["epsilon 0.02"]["seed"], saved["epsilon 0.02"]["source"]) == (0, str(run_dir))
    assert compare_main([str(run_dir), "--metric", "eval_max_x", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["groups"]["ddqn"]["scores"] == [seed["eval"]["mean_max_x_pos"]]

    # The same command again: nothing trained, the same figures.
    code, again, _ = bench(capsys, tmp_path, "--total-steps", "120")
    assert code == 0 and again["seeds"][0].pop("status") == "done" and seed.pop("status") == "new"
    assert again["seeds"][0] == seed and again["ratio"] == first["ratio"]
    assert (run_dir / "episodes.csv").read_bytes() == log

    # A larger budget continues the run; it keeps its epsilon schedule (40 % of its first budget).
    code, more, _ = bench(capsys, tmp_path, "--total-steps", "200")
    assert code == 0
    (seed,) = more["seeds"]
    assert (seed["status"], seed["agent_steps"]) == ("continue", 200)
    assert seed["config_changes"] == {"epsilon_steps": 48} and more["settings"]["epsilon_steps"] == 80
    continued = (run_dir / "episodes.csv").read_bytes()
    assert continued.startswith(log) and len(continued) > len(log)

    # Another config in the same run directory is refused, naming what differs.
    code, _, err = bench(capsys, tmp_path, "--total-steps", "200", "--lr", "0.001")
    assert code == 1 and "lr 0.00025 there, 0.001 here" in err and err.count("\n") == 1


def test_the_evaluation_curve_and_the_best_snapshot_are_reported_from_evaluations_csv(capsys, tmp_path):
    code, res, _ = bench(capsys, tmp_path, "--total-steps", "400", "--eval-every", "40", "--learning-starts", "32",
                         "--train-every", "2", "--target-every", "50", "--fresh-episodes", "5")
    assert code == 0
    (seed,) = res["seeds"]
    run_dir = tmp_path / "learn-seed0"
    with open(run_dir / "evaluations.csv", newline="") as f:
        evals = list(csv.DictReader(f))
    d = seed["during"]
    assert d["evaluations"] == len(evals) == 10
    cleared = [r for r in evals if r["greedy_flag"] == "1"]
    assert cleared, "the corridor is learned within 400 agent steps"
    assert d["first_greedy_clear"] == {"agent_steps": int(cleared[0]["agent_steps"]),
                                       "episodes": int(cleared[0]["episodes"]),
                                       "minutes": round(float(cleared[0]["wall_seconds"]) / 60, 2)}
    fifty = [r for r in evals if float(r["win_rate"]) >= 0.5]
    assert d["first_win_rate_50"]["agent_steps"] == int(fifty[0]["agent_steps"])
    assert d["last5_win_rate"] == pytest.approx(sum(float(r["win_rate"]) for r in evals[-5:]) / 5)
    assert d["last5_mean_max_x"] == pytest.approx(sum(float(r["mean_max_x"]) for r in evals[-5:]) / 5)
    assert d["eval_seconds"] == pytest.approx(sum(float(r["eval_seconds"]) for r in evals))
    assert d["eval_share"] == pytest.approx(d["eval_seconds"] / seed["train_seconds"])
    best = json.loads((run_dir / "best.json").read_text())
    assert seed["best"]["agent_steps"] == best["agent_steps"]
    assert seed["best"]["chosen_by"] == {k: best[k] for k in ("win_rate", "mean_max_x", "greedy_flag")}
    # The corridor's learned policy wins its fresh episodes too, and the greedy one; random seldom does.
    assert seed["best"]["eval"]["episodes"] == 5 and seed["best"]["greedy"] == {"flag": True, "max_x_pos": 5}
    assert seed["best"]["eval"]["win_rate"] >= 0.8 > seed["random"]["win_rate"]
    assert res["greedy_clears_during"] == 1 and res["mean_best_win_rate"] == seed["best"]["eval"]["win_rate"]
    # The sticky-actions evaluation (default p 0.25) plays the best snapshot on draws of its own; the
    # corridor has no frames to repeat, so its learned policy wins there too.
    st = seed["sticky"]
    assert (st["p"], st["params"], st["eval"]["episodes"]) == (0.25, "best", 5) and st["greedy"]["flag"]
    assert res["mean_sticky_win_rate"] == st["eval"]["win_rate"] >= 0.8
    assert seed["demo"] is None  # no demonstration
    print_learn(res)  # the table bench.py learn prints without --json
    table = capsys.readouterr().out
    assert f"sticky actions p=0.25 (best): fresh win {100 * st['eval']['win_rate']:.0f} %" in table
    assert "first greedy clear " in table and "demonstration:" not in table


def test_without_sticky_actions_there_is_no_sticky_evaluation(capsys, tmp_path):
    code, res, _ = bench(capsys, tmp_path, "--total-steps", "60", "--sticky", "0")
    assert code == 0 and "sticky" not in res["seeds"][0] and res["mean_sticky_win_rate"] is None


@pytest.mark.parametrize("p", ["1", "-0.1", "1.5"])
def test_bad_sticky_exits_2(p, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        bench_main(["learn", "--sticky", p, "--run-root", str(tmp_path)])
    assert e.value.code == 2 and f"--sticky {float(p)}: a probability in [0, 1)" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_demonstrations_search_time_is_added_to_the_first_greedy_clear(tmp_path):
    config = Config(demo="search")
    run_dir = tmp_path / "demo-seed0"
    cache = cache_path(demo_cache(run_dir), 1, 1, "paper", 4, "paper")
    cache.parent.mkdir(parents=True)
    shutil.copy(DEMO_1_1, cache)
    demo = read_demo(cache)
    during = {"first_greedy_clear": {"agent_steps": 30_000, "episodes": 90, "minutes": 12.5}}
    figures = demo_figures(config, run_dir, during)
    assert figures == {"agent_steps": 304, "search_minutes": round(demo.search_seconds / 60, 2),
                       "first_greedy_clear_minutes_with_search": round(12.5 + demo.search_seconds / 60, 2)}
    assert demo_figures(config, run_dir, {"first_greedy_clear": None})["first_greedy_clear_minutes_with_search"] is None
    assert demo_figures(Config(), run_dir, during) is None  # no demonstration
    assert demo_figures(config, tmp_path / "elsewhere" / "x", during) is None  # none searched there
    # With repairs (--demo-repairs), their searches' time is added too, from their cache beside the demonstration.
    from jax_mario.demo.repairs import FORMAT, Repair, repairs_path

    made = [Repair(100, 0, list(demo.actions), True, 90.0), Repair(200, 1, list(demo.actions[:201]), False, 30.0)]
    repairs_path(cache.parent, demo, 2).write_text(json.dumps(
        {"format": FORMAT, "demo": list(demo.actions), "seed": 0, "repairs": [r.__dict__ for r in made]}))
    figures = demo_figures(config.replace(demo_repairs=2), run_dir, during)
    assert (figures["repairs"], figures["repairs_at_flag"], figures["repair_minutes"]) == (2, 1, 2.0)
    assert figures["first_greedy_clear_minutes_with_search"] == round(12.5 + demo.search_seconds / 60 + 2.0, 2)


def test_a_run_without_evaluations_reports_none(capsys, tmp_path):
    code, res, _ = bench(capsys, tmp_path, "--total-steps", "60")
    assert code == 0
    assert res["seeds"][0]["during"] is None and res["seeds"][0]["best"] is None and res["mean_best_win_rate"] is None


def test_bad_fresh_episodes_exit_2(capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        bench_main(["learn", "--fresh-episodes", "0", "--run-root", str(tmp_path)])
    assert e.value.code == 2 and "--fresh-episodes 0: must be >= 1" in capsys.readouterr().err
