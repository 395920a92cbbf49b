"""README.md's headline figures agree with the logs in results/ (issue 36, "The records").

Each test recomputes figures of the README's front-door paragraph or its Results table from the
run directories under results/ (evaluations.csv, episodes.csv, bench.json, evaluate.json, the
perturbation and ensemble JSONs), formats them as the README prints them and asserts that the
README says so: the figures were hand-copied and drifted (18 for 12 of the last 22 evaluations,
1,753 for 1,752, 637 for 636). Plain csv and json, no project import: the package is being laid
out anew and its readers (rundir's) load the emulator; so no JAX, no emulator, under a second.
"""

from __future__ import annotations

import ast
import csv
import json
from decimal import ROUND_HALF_UP, Decimal
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
SEEDS = (0, 1, 2)


# --- reading the logs ------------------------------------------------------------------------


@cache
def csv_rows(path: str, columns: tuple[str, ...] | None = None) -> tuple[dict, ...]:
    """A CSV log's rows as floats, of ``columns`` only if given (a column a log lacks reads 0, as
    rundir does for logs older than it); episodes.csv is long, so only what a figure needs."""
    with open(RESULTS / path, newline="") as f:
        rows = list(csv.DictReader(f))
    keep = columns or (tuple(rows[0]) if rows else ())
    return tuple({c: float(r.get(c) or 0) for c in keep} for r in rows)


@cache
def read_json(path: str) -> dict:
    return json.loads((RESULTS / path).read_text())


def evaluations(run: str, until: int | None = None) -> tuple[dict, ...]:
    """A run's evaluations during training, those at or before agent step ``until`` (a 1M run read at
    300,000 as if it had stopped there, as bin/compare.py --until reads it)."""
    rows = csv_rows(f"{run}/evaluations.csv")
    return rows if until is None else tuple(r for r in rows if r["agent_steps"] <= until)


def bench_seed(path: str) -> dict:
    """The one seed's report in a bench.py learn JSON (each run here trained a single seed)."""
    (seed,) = read_json(path)["seeds"]
    return seed


def last_mean(rows, column: str, k: int = 5) -> float:
    """The mean of ``column`` over the last ``k`` evaluations: the README's "last five"."""
    values = [r[column] for r in rows[-k:]]
    return sum(values) / len(values)


def first_clear(rows) -> dict:
    """The first evaluation whose greedy episode reached the flag."""
    return next(r for r in rows if r["greedy_flag"])


def clears(rows) -> int:
    return sum(1 for r in rows if r["greedy_flag"])


# --- formatting as the README prints -----------------------------------------------------------


def whole(x: float) -> str:
    """``x`` rounded half up to a whole number with thousands commas (x_pos, steps, minutes).
    Rounded once, from the log: rounding compare.py's one-decimal 1752.5 again made 1,753 of 1,752.48."""
    return f"{Decimal(repr(float(x))).quantize(Decimal(1), ROUND_HALF_UP):,}"


def one_place(x: float) -> str:
    """``x`` rounded half up to one decimal (minutes, a mean win rate such as 3.3 %)."""
    return f"{Decimal(repr(float(x))).quantize(Decimal('0.1'), ROUND_HALF_UP):,}"


def pct(rate: float) -> str:
    """A win rate in [0, 1] as the README's whole percent, without the sign: 0.66 -> "66"."""
    return whole(rate * 100)


def listed(items) -> str:
    """The README's list of three: "a, b and c"."""
    *head, tail = items
    return f"{', '.join(head)} and {tail}"


# --- the comparison ----------------------------------------------------------------------------


@cache
def readme() -> str:
    return (ROOT / "README.md").read_text(encoding="utf-8")


def flat(text: str) -> str:
    """Whitespace collapsed and bold markers dropped: a figure may wrap a line or be emphasised."""
    return " ".join(text.replace("**", "").split())


def assert_stated(*figures: str, text: str | None = None) -> None:
    """Every figure, as formatted from the logs, appears in README.md (or ``text``)."""
    page = flat(readme() if text is None else text)
    missing = [f for f in figures if flat(f) not in page]
    assert not missing, f"README.md does not state {missing}: recompute them from results/ and correct it"


# --- the figures -------------------------------------------------------------------------------


def pure_rl_300k() -> list[str]:
    """The Results table's first row: the flag preset, seeds 0, 1, 2, read to 300,000 steps."""
    runs = [evaluations(f"flag-eval/flag-seed{s}", until=300_000) for s in SEEDS]
    rates = [last_mean(r, "win_rate") for r in runs]
    xs = [last_mean(r, "mean_max_x") for r in runs]
    benches = [bench_seed(f"flag-eval/flag-seed{s}/bench.json") for s in SEEDS]
    assert sum(clears(r) for r in runs) == 0, "a greedy clear by 300,000: the row's 'no clear' is wrong"
    # Of three runs the 95 % bootstrap CI of the mean is [min, max]: each all-equal resample has
    # probability 1/27 > 2.5 %, so both percentiles fall on the extremes (bin/compare.py's CI).
    return [
        f"no clear in any of the {sum(len(r) for r in runs)} evaluations",
        "the furthest: " + ", ".join(whole(max(e["greedy_max_x"] for e in r)) for r in runs),
        f"last five evaluations {one_place(sum(rates) / 3 * 100)} %"
        f" ({', '.join(pct(v) for v in rates)} %; 95 % CI [{pct(min(rates))}, {pct(max(rates))}])",
        f"fresh, 100 episodes: {', '.join(pct(b['best']['eval']['win_rate']) for b in benches)} % (best snapshots),"
        f" {', '.join(pct(b['eval']['win_rate']) for b in benches)} % (last)",
        f"{whole(sum(xs) / 3)} ({', '.join(whole(x) for x in xs)}; last five)",
    ]


def one_million() -> list[str]:
    """The table's second row: seed 0 continued to 1,000,000 steps, its 100 evaluations."""
    rows = evaluations("flag-eval/flag-seed0")
    bench = bench_seed("flag-eval/flag-seed0/bench-1m.json")
    clear = first_clear(rows)
    fresh = read_json("perturbation/flag-seed0-clear-500k-fresh100.json")
    sticky = read_json("perturbation/flag-seed0-clear-500k-sticky100.json")
    greedy = [r["greedy_flag"] for r in rows]
    return [
        f"{whole(bench['train_episodes'])} episodes, {whole(bench['train_seconds'] / 60)} min",
        f"first at {whole(clear['agent_steps'])} steps ({whole(clear['wall_seconds'] / 60)} min)",
        f"{clears(rows)} of {len(rows)} evaluations clear it, {whole(sum(greedy[-22:]))} of the last 22,"
        f" {whole(sum(greedy[-30:]))} of the last 30",
        f"mean of the last five evaluations {pct(last_mean(rows, 'win_rate'))} %",
        f"fresh, 100 episodes: {pct(bench['eval']['win_rate'])} % (last params),"
        f" {pct(bench['best']['eval']['win_rate'])} % (best snapshot, chosen at"
        f" {pct(bench['best']['chosen_by']['win_rate'])} %), {pct(fresh['win_rate'])} % (the 500,000 clear),"
        f" {pct(sticky['win_rate'])} % and {pct(bench['sticky']['eval']['win_rate'])} % under sticky actions"
        " (500k clear, best)",
        f"{whole(last_mean(rows, 'mean_max_x'))} (last five); {whole(bench['eval']['mean_max_x_pos'])} (last, fresh)",
    ]


def ensemble() -> list[str]:
    """The table's third row: four snapshots of that run as one policy, on the 500,000 clear's draws."""
    ens = read_json("ensemble/flag-seed0-4snapshots-fresh100.json")
    alone = read_json("perturbation/flag-seed0-clear-500k-fresh100.json")
    return [f"fresh, 100 episodes: {pct(ens['win_rate'])} % (the 500,000 clear alone: {pct(alone['win_rate'])} %,"
            f" the same draws) | {whole(ens['mean_max_x'])} |"]


def demo_preset() -> list[str]:
    """The table's demonstration row: the demo preset, seeds 0, 1, 2, 100,000 steps."""
    runs = [evaluations(f"demo/demo-seed{s}") for s in SEEDS]
    benches = [bench_seed(f"demo/demo-seed{s}/bench.json") for s in SEEDS]
    minutes = [one_place(b["demo"]["first_greedy_clear_minutes_with_search"]) for b in benches]
    return [
        "first at the " + listed([f"{whole(first_clear(r)['agent_steps'])}-" for r in runs]) + "step evaluations",
        f"({minutes[0]} min on the Xeon, {minutes[1]} and {minutes[2]} min on the EPYC",
        f"{listed([str(clears(r)) for r in runs])} of {len(runs[0])} evaluations clear it",
        f"fresh, 100 episodes: {listed([pct(b['best']['eval']['win_rate']) for b in benches])} % (best snapshots),"
        f" {listed([pct(b['eval']['win_rate']) for b in benches])} % (last); under sticky actions p = 0.25:"
        f" {listed([pct(b['sticky']['eval']['win_rate']) for b in benches])} %",
        f"{listed([whole(b['best']['eval']['mean_max_x_pos']) for b in benches])} (best)",
    ]


# The paper's comparison: each variant's three trials, one a seed, spread over four sweeps.
TRIALS = {"ddqn": ("exp-a/ddqn-seed0", "exp-b/ddqn-seed1", "exp-d/ddqn-seed2"),
          "dqn": ("exp-a/dqn-seed0", "exp-b/dqn-seed1", "exp-d/dqn-seed2"),
          "dqn-target": ("exp-a/dqn-target-seed0", "exp-c/dqn-target-seed1", "exp-d/dqn-target-seed2")}


def trained_max_x(trial: str, last: int = 100) -> float:
    """Mean max x_pos of a trial's last ``last`` training episodes from the level start."""
    start = [r for r in csv_rows(f"{trial}/episodes.csv", ("max_x_pos", "restarted")) if not r["restarted"]]
    return sum(r["max_x_pos"] for r in start[-last:]) / len(start[-last:])


def variants() -> list[str]:
    """The table's DQN-versus-DDQN row: the flag preset, 100,000 steps, three seeds a variant."""
    after = {v: [read_json(f"{t}/evaluate.json")["epsilon 0.02"] for t in ts] for v, ts in TRIALS.items()}
    greedy2 = {v: read_json(f"{ts[2]}/evaluate.json")["epsilon 0"]["max_max_x_pos"] for v, ts in TRIALS.items()}
    assert all(e["win_rate"] == 0 for es in after.values() for e in es), "a win after training: '0 %' is wrong"
    assert greedy2["dqn"] == greedy2["dqn-target"], "the two DQN variants' seed-2 greedy runs part ways"
    x = {v: whole(sum(e["mean_max_x_pos"] for e in es) / 3) for v, es in after.items()}
    t = {v: whole(sum(trained_max_x(trial) for trial in ts) / 3) for v, ts in TRIALS.items()}
    return [f"die at the first Goomba (x_pos {whole(greedy2['dqn'])}) on seed 2",
            f"DDQN {x['ddqn']}, DQN {x['dqn']}, DQN + target {x['dqn-target']};"
            f" in training (last 100 episodes) DDQN {t['ddqn']}, DQN {t['dqn']}, DQN + target {t['dqn-target']}"]


def random_policy() -> list[str]:
    """The table's random-policy row: 20 episodes of exp-a's, 100 of the 1M run's bench."""
    twenty = read_json("exp-a/random.json")
    hundred = bench_seed("flag-eval/flag-seed0/bench-1m.json")["random"]
    return [f"{whole(twenty['mean_max_x_pos'])} (best {whole(twenty['max_max_x_pos'])}),"
            f" {twenty['episodes']} episodes; {whole(hundred['mean_max_x_pos'])} over {hundred['episodes']}"]


def front_door() -> list[str]:
    """The paragraphs above the set-up: the shipped agent (issue 37's final figures: the 420k clear fine-tuned 800k
    agent steps more, the last 200k at a quarter of the learning rate), the one it replaced (the fine-tune's 600k
    params), the demo preset's, pure RL's first clear and its robustness."""
    before = read_json("robust/flag-tepsilon-seed0/clear-0000420000.json")
    clear = read_json("robust/fork-lr-seed0/clear-0000800000.json")  # its wall seconds count the fine-tune's before
    final = [read_json(f"robust/final/fork-lr-800k-{w}.json") for w in ("eps002-seed3005", "sticky025-eps002-seed3006")]
    old = [read_json(f"robust/final/ft-plain-seed0-600k-{w}.json")
           for w in ("eps002-seed3003", "sticky025-eps002-seed3004")]
    probe_ship = read_json("perturbation/fork-lr-seed0-clear-800k-every4.json")
    probe_old = read_json("perturbation/ft-plain-seed0-clear-600k-every4.json")
    demo = bench_seed("demo/demo-seed0/bench.json")
    rows = evaluations("flag-eval/flag-seed0")
    first = first_clear(rows)
    upto = [r for r in rows if r["agent_steps"] <= 780_000]
    share = sum(r["eval_seconds"] for r in upto) / upto[-1]["wall_seconds"]
    for f in (final, old):
        assert [(x["episodes"], x["epsilon"], x["sticky"]) for x in f] == [(1000, 0.02, 0.0), (1000, 0.02, 0.25)]
    rate = [f"{pct(f['win_rate'])} % [{pct(f['win_rate_ci'][0])}, {pct(f['win_rate_ci'][1])}]" for f in final]
    lost = round(probe_ship["lost"] * probe_ship["branches"])
    return [
        f"to its greedy clear at {whole(before['agent_steps'])} agent steps, then fine-tuned"
        f" {whole(clear['agent_steps'])} agent steps more",
        f"{whole(before['agent_steps'] + clear['agent_steps'])} agent steps and"
        f" {whole((before['wall_seconds'] + clear['wall_seconds']) / 60)} minutes of training in all",
        f"it wins {rate[0]} at the paper's epsilon 0.02 and {rate[1]} under sticky actions",
        f"loses the episode {pct(probe_ship['lost'])} % of the time ({lost} of {probe_ship['branches']};",
        f"won {pct(old[0]['win_rate'])} % and {pct(old[1]['win_rate'])} % of 1,000 each way"
        f" and lost {pct(probe_old['lost'])} % of its wrong actions",
        f"greedily but won {pct(demo['best']['eval']['win_rate'])} % of 100 fresh episodes and"
        f" {pct(demo['sticky']['eval']['win_rate'])} % under sticky actions",
        f"first cleared 1-1 greedily at {whole(first['agent_steps'])} agent steps (the flag preset, seed 0,"
        f" {whole(first['wall_seconds'] / 60)} minutes",
        f"({whole(rows[-1]['episodes'])} episodes) the mean of its last five evaluations is"
        f" {pct(last_mean(rows, 'win_rate'))} %",
        f"{one_place(share * 100)} % of the wall time over the first {whole(upto[-1]['agent_steps'])} steps",
    ]


# --- the tests ---------------------------------------------------------------------------------


def test_pure_rl_300k_row():
    """Results table, pure RL at 300,000 steps: no clear in 90 evaluations, the furthest greedy runs,
    the last-five win rates and mean max x_pos with their mean and CI (flag-eval/flag-seed{0,1,2}/
    evaluations.csv read to 300,000), fresh win rates (their bench.json)."""
    assert_stated(*pure_rl_300k())


def test_one_million_row():
    """Results table, seed 0 to 1,000,000 steps: episodes and minutes, first greedy clear, "32 of 100 ...
    12 of the last 22, 18 of the last 30", last-five 66 % and 2,783 (flag-eval/flag-seed0/evaluations.csv),
    fresh figures (bench-1m.json, perturbation/flag-seed0-clear-500k-{fresh,sticky}100.json)."""
    assert_stated(*one_million())


def test_ensemble_row():
    """Results table, the snapshot ensemble: 67 % and 2,761 (ensemble/flag-seed0-4snapshots-fresh100.json)
    against the 500,000 clear alone on the same draws (perturbation/flag-seed0-clear-500k-fresh100.json)."""
    assert_stated(*ensemble())


def test_demo_preset_row():
    """Results table, the demo preset: first greedy clears, their minutes with the search, clears of 20
    (demo/demo-seed{0,1,2}/evaluations.csv, bench.json), fresh and sticky win rates and mean max x_pos
    of the best snapshots (bench.json)."""
    assert_stated(*demo_preset())


def test_variants_row():
    """Results table, DQN versus DDQN: mean max x_pos after training, 782/636/593 (exp-*/*-seed*/
    evaluate.json), in training 944/712/727 (their episodes.csv, last 100 from the level start), the
    seed-2 greedy death at 314."""
    assert_stated(*variants())


def test_random_policy_row():
    """Results table, the random policy: 802 (best 2,010) over 20 episodes (exp-a/random.json), 675 over
    100 (flag-eval/flag-seed0/bench-1m.json)."""
    assert_stated(*random_policy())


def test_front_door():
    """The README's opening paragraphs: the shipped agent's steps, minutes, 64 % and 50 % of 1,000 with their
    intervals (robust/final/), the one it replaced's 59 % and 37 %, the demo preset's 19 % and 1 %
    (demo/demo-seed0/bench.json), the probes' 15 % and 13 % (perturbation/*-every4.json), pure RL's first clear,
    6,790 episodes, 66 % and the evaluations' 5.5 % of the wall time (flag-eval/flag-seed0/evaluations.csv)."""
    assert_stated(*front_door())


@pytest.mark.parametrize("figures, right, wrong", [
    (one_million, "12 of the last 22", "18 of the last 22"),
    (pure_rl_300k, "(1,752, 1,752, 1,413; last five)", "(1,752, 1,753, 1,413; last five)"),
    (variants, "DQN 636,", "DQN 637,"),
    (demo_preset, "8, 13 and 12 of 20", "8, 13 and 13 of 20"),
    (front_door, "[47, 53]", "[47, 54]"),
])
def test_a_planted_wrong_figure_fails(figures, right, wrong):
    """The check bites: the README with one figure planted wrong (issue 36's own errors among them)
    fails the same comparison that the true README passes."""
    planted = readme().replace(right, wrong)
    assert planted != readme(), f"{right!r} is no longer in README.md: pick another figure to plant"
    assert_stated(*figures())
    with pytest.raises(AssertionError, match="does not state"):
        assert_stated(*figures(), text=planted)


def test_rounding_half_up_from_the_log():
    """whole() rounds the logged value once, half up: seed 1's 1,752.48 and DQN's 636.48 read 1,752 and
    636 (not compare.py's 1752.5 and 636.5 rounded again)."""
    assert (whole(1752.4800000000002), whole(636.4833333), whole(2.5), whole(42241.68 / 60)) == \
        ("1,752", "636", "3", "704")
    assert (one_place(3.3333), one_place(13.86), pct(0.6599999999999999)) == ("3.3", "13.9", "66")


def test_imports_nothing_heavy():
    """This module stays a quick text check: it imports neither JAX, the emulator nor the package
    (whose readers load the emulator and are moving); the suite's conftest may, this file must not."""
    tree = ast.parse(Path(__file__).read_text(encoding="utf-8"))
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    heavy = {n for n in names if n.split(".")[0] in {"jax", "jaxlib", "flax", "nes_py", "gym_super_mario_bros",
                                                    "jax_mario", "numpy"}}
    assert not heavy, heavy
