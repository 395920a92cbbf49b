"""The win rate's 95 % Wilson interval beside every evaluation's rate (issue 37's protocol)."""

import math

import pytest

from jax_mario.playback.episodes import summarize, wilson_interval


def wilson_by_hand(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson (1927): (p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)."""
    p = k / n
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)


@pytest.mark.parametrize("k, n", [(19, 100), (0, 100), (100, 100), (900, 1000), (1, 3)])
def test_the_interval_is_wilsons(k, n):
    assert wilson_interval(k, n) == pytest.approx(wilson_by_hand(k, n), abs=1e-12)


def test_known_values_and_the_summary_carries_it():
    lo, hi = wilson_interval(19, 100)  # the shipped agent's 19 of 100
    assert (round(lo, 4), round(hi, 4)) == (0.1251, 0.2778)
    assert wilson_interval(0, 100)[0] == 0.0 and wilson_interval(0, 100)[1] == pytest.approx(0.0370, abs=1e-4)
    rows = [{"reward": 1.0, "max_x_pos": 10, "flag_get": i < 9, "length": 5} for i in range(10)]
    s = summarize(rows)
    assert s["win_rate"] == 0.9 and s["win_rate_ci"] == pytest.approx(list(wilson_by_hand(9, 10)))


# -- evaluate.py --envs: the lockstep players, both cores -------------------------------------


def _lockstep(capsys, envs: int) -> dict:
    import json
    from pathlib import Path

    from jax_mario.cli.evaluate import evaluate_main

    model = Path(__file__).resolve().parents[2] / "models" / "ddqn-1-1.msgpack"
    # Three episodes: on two environments one of them plays two, so an episode's draws follow it, not its slot.
    assert evaluate_main([str(model), "--episodes", "3", "--epsilon", "0.02", "--seed", "5", "--envs", str(envs),
                          "--json"]) == 0
    captured = capsys.readouterr()
    return {**json.loads(captured.out), "stderr": captured.err}


def test_the_figures_do_not_depend_on_the_number_of_environments(capsys):
    one, two = _lockstep(capsys, 1), _lockstep(capsys, 2)
    assert one["per_episode"] == two["per_episode"] and two["envs"] == 2
    # Progress on stderr as episodes end (a 1,000-episode figure takes most of an hour), the last line the total.
    lines = [line for line in two["stderr"].splitlines() if line.startswith("episode ")]
    wins = sum(r["flag_get"] for r in two["per_episode"])
    assert [line.split(":")[0] for line in lines] == ["episode 1/3", "episode 2/3", "episode 3/3"]
    assert lines[-1].startswith(f"episode 3/3: {wins} won ({100 * wins / 3:.0f} %), ")
    assert one["win_rate_ci"] == pytest.approx(list(wilson_interval(sum(r["flag_get"] for r in one["per_episode"]), 3)))


@pytest.mark.parametrize("flags", [["--random", "--envs", "0"], ["--random", "--envs", "2", "--record", "x.gif"],
                                   ["models/ddqn-1-1.msgpack", "--envs", "2", "--trace", "t.csv"]])
def test_bad_envs_are_refused_in_one_line(capsys, flags):
    from jax_mario.cli.evaluate import evaluate_main

    with pytest.raises(SystemExit) as e:
        evaluate_main(flags)
    assert e.value.code == 2 and "invalid --envs" in capsys.readouterr().err
