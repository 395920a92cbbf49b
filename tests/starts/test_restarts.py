"""Frontier restarts: save states on the real emulator, the archive's draws, exact resume."""

import csv
import json

import numpy as np
import pytest
from runs import resumed_equals_one_go, rows, train

from jax_mario.config import Config
from jax_mario.envs.actors import ThreadActors, make_actors
from jax_mario.envs.corridor import Corridor
from jax_mario.envs.mario import make_env
from jax_mario.envs.sticky import delays, unpack
from jax_mario.starts.frontier import (
    Archive,
    FrontierRestarts,
    cell_weights,
    difficulty_weights,
)
from jax_mario.training.trainer import Trainer

# Run right with jumps: survives the first Goomba and gets past x_pos 400 within 60 steps.
RUN = [4] * 12 + [1] * 4


def run_actions(n: int) -> list[int]:
    return (RUN * (n // len(RUN) + 1))[:n]


def play(env, actions):
    out = []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        out.append((obs, r, terminated, truncated, info))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("reward", ["paper", "package"])
def test_a_restored_episode_goes_on_exactly_as_the_original(reward):
    """After a restore, frames, rewards, terminations and infos are those the original episode
    produced from that state, in another environment instance too; the first step pays x
    progress from the saved x_pos, not from the level start."""
    actions = run_actions(70)
    original = make_env(reward=reward, stall_steps=30)
    original.reset(seed=0)
    before = play(original, actions[:30])
    saved = original.snapshot()
    x_saved = before[-1][4]["x_pos"]
    assert x_saved > 200
    after = play(original, actions[30:])

    other = make_env(reward=reward, stall_steps=30)
    other.reset(seed=3)
    play(other, [0, 0, 2])  # somewhere else entirely first
    obs, info = other.restore(saved)
    np.testing.assert_array_equal(obs, before[-1][0])
    assert info["x_pos"] == x_saved and info["time"] == before[-1][4]["time"]
    again = play(other, actions[30:])
    assert len(again) == len(after) > 10
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(after, again):
        np.testing.assert_array_equal(o1, o2)
        assert (r1, te1, tr1) == (r2, te2, tr2)
        assert i1 == i2
    # The first step's reward is a few pixels of progress, not the ~200 px jump from the start.
    assert abs(again[0][1]) <= 4 * 3 + 1


def test_a_finished_episode_has_no_snapshot():
    env = make_env()
    env.reset()
    *_, (_, _, terminated, _, info) = play(env, [1] * 3000)  # walks right into the first Goomba (~40 steps)
    assert terminated and not info["flag_get"]
    with pytest.raises(RuntimeError, match="finished episode"):
        env.snapshot()


def test_replaying_the_path_returns_to_the_same_state_as_the_save():
    """The actors return to a cell from their cached save state, or, without one (another
    process, or after a resume), by replaying the path: the same observation and info."""
    actions = run_actions(40)
    hit, miss = ThreadActors(make_env, 1), ThreadActors(make_env, 1)
    try:
        hit.reset(seed=0)
        miss.reset(seed=0)
        for a in actions:
            hit.step([a])
        hit.save(0, 7)
        assert 7 not in miss.saves
        o1, i1 = hit.restore(0, 7, actions)
        o2, i2 = miss.restore(0, 7, actions)
        np.testing.assert_array_equal(o1, o2)
        assert i1 == i2 and 7 in miss.saves
        s1, s2 = hit.step([1]), miss.step([1])
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[5] == s2[5]
    finally:
        hit.close()
        miss.close()


def test_process_actors_restore_the_same_state_as_threads():
    actions = run_actions(24)
    threads, procs = make_actors("threads", make_env, 1), make_actors("processes", make_env, 1)
    try:
        for actors in (threads, procs):
            actors.reset(seed=0)
            for a in actions:
                actors.step([a])
            actors.save(0, 1)
            actors.step([0])
        o1, i1 = threads.restore(0, 1, actions)
        o2, i2 = procs.restore(0, 1, actions)
        np.testing.assert_array_equal(o1, o2)
        assert i1 == i2
        procs.forget(0, 1)
        o3, _ = procs.restore(0, 1, actions)  # no save left in the worker: replays the path
        np.testing.assert_array_equal(o1, o3)
    finally:
        threads.close()
        procs.close()


def test_cell_weights_and_probabilities_by_hand():
    np.testing.assert_allclose(cell_weights([0, 3], [8, 0]), [1 + 1 / 3, 1 / 2 + 1])
    a = Archive(32)
    a.add(1, [], 40)
    a.add(3, [1, 1], 100)
    a.add(3, [4], 101)  # a cell keeps the first state that reached it
    assert a.cells[3].path == [1, 1] and a.cell_of(100) == 3
    a.cells[1].chosen, a.cells[1].seen = 0, 8
    a.cells[3].chosen = 3
    keys, p = a.probabilities()
    assert keys == [1, 3]
    np.testing.assert_allclose(p, np.array([4 / 3, 3 / 2]) / (4 / 3 + 3 / 2))
    rng = np.random.default_rng(0)
    draws = [a.choose(rng) for _ in range(2000)]
    assert a.cells[1].chosen + a.cells[3].chosen == 2003
    # The often-seen cell keeps a seen term of 1/3, the never-seen one of 1, while both chosen
    # terms shrink: the frontier cell is drawn about three times in four.
    assert 400 < draws.count(1) < 700 and draws.count(1) + draws.count(3) == 2000


def test_difficulty_weights_by_hand():
    """Florensa et al. (2017)'s intermediate difficulty: q = (won + 1) / (tried + 2), W = q (1 - q)."""
    np.testing.assert_allclose(difficulty_weights([0, 2, 8, 8], [0, 1, 8, 0]),
                               [1 / 4, 1 / 4, 0.9 * 0.1, 0.1 * 0.9])
    a = Archive(100, "difficulty", reach=200)
    a.add(1, [], 100)
    a.add(2, [3], 200)
    for max_x, flag in [(150, False), (299, False), (300, False), (120, True)]:
        a.outcome(1, max_x, flag)  # won: 300 px (100 + 200) or the flag
    assert (a.cells[1].tried, a.cells[1].won) == (4, 2) and a.cells[1].chosen == 0
    keys, p = a.probabilities()
    # cell 1: q = 3/6, W = 1/4; cell 2, untried: q = 1/2, W = 1/4
    assert keys == [1, 2]
    np.testing.assert_allclose(p, [0.5, 0.5])
    for _ in range(8):
        a.outcome(2, 200, False)  # never gets past: q = 1/10
    np.testing.assert_allclose(a.probabilities()[1], np.array([0.25, 0.09]) / 0.34)
    with pytest.raises(ValueError, match="valid choices are 'count', 'difficulty'"):
        Archive(10, "uniform")


def test_episodes_from_a_cell_count_their_outcome_there():
    r, actors = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, weights="difficulty", reach=15), None
    actors = Recorder()
    for t, x in enumerate([10, 20, 30], start=1):
        r.after_step(actors, 0, list(range(t)), x, ended=False)
    r.after_step(actors, 0, [0, 1, 2, 3], 31, ended=True)  # a from-start episode: no cell's outcome
    assert sorted(r.archive.cells) == [1, 2] and all(c.tried == 0 for c in r.archive.cells.values())
    outcomes = []
    for xs, flag in [([24, 22], False), ([30, 12], False), ([5], True)]:
        assert r.start(actors, 0) is not None
        cell = r.streams[0].start_cell
        for t, x in enumerate(xs, start=1):
            r.after_step(actors, 0, [9] * t, x, ended=t == len(xs), flag=flag and t == len(xs))
        start_x = r.archive.cells[cell].x_pos
        outcomes.append((cell, flag or max(xs) >= start_x + 15))
    for cell in (1, 2):
        c = r.archive.cells[cell]
        assert (c.tried, c.won) == (sum(k == cell for k, _ in outcomes), sum(k == cell and w for k, w in outcomes))
    # The counts travel in the checkpoint; a state without them (an older run) loads as zeros.
    copy = FrontierRestarts(1, prob=1.0, cell_width=10, every=1, seed=0, weights="difficulty", reach=15)
    copy.load_state(json.loads(json.dumps(r.state())))
    assert copy.archive.cells == r.archive.cells and copy.streams == r.streams
    old = json.loads(json.dumps(r.state()))
    for _, cell in old["archive"]["cells"]:
        del cell["tried"], cell["won"]
    for stream in old["streams"]:
        del stream["max_x"]
    copy.load_state(old)
    assert all(c.tried == c.won == 0 for c in copy.archive.cells.values()) and copy.streams[0].max_x == 0


class Recorder:
    """Actors stand-in that records the save-state calls (the archive's own logic under test)."""

    def __init__(self):
        self.calls = []

    def save(self, i, key):
        self.calls.append(("save", i, key))

    def forget(self, i, key):
        self.calls.append(("forget", i, key))

    def restore(self, i, key, path):
        self.calls.append(("restore", i, key, list(path)))
        return np.zeros((4, 84, 84), np.uint8), {"x_pos": 0}


def test_a_state_enters_the_archive_only_once_it_has_survived_a_save_interval():
    r, actors = FrontierRestarts(2, prob=1.0, cell_width=10, every=2, seed=0), Recorder()
    acts = []
    for t, x in enumerate([5, 12, 14, 25], start=1):  # save points at t = 2 (x 12) and t = 4 (x 25)
        acts.append(t)
        r.after_step(actors, 0, acts, x, ended=False)
    assert actors.calls == [("save", 0, 1), ("save", 0, 2)]
    assert list(r.archive.cells) == [1] and r.archive.cells[1].path == [1, 2]
    r.after_step(actors, 1, [9, 9], 27, ended=False)  # cell 2 is on offer in stream 0 already
    assert actors.calls[-1] == ("save", 0, 2)
    r.after_step(actors, 0, acts + [5], 3, ended=True)  # died: the offer of cell 2 is withdrawn
    assert actors.calls[-1] == ("forget", 0, 2) and 2 not in r.archive
    assert r.start(actors, 0) is not None and actors.calls[-1] == ("restore", 0, 1, [1, 2])
    assert r.path(0) == [1, 2]
    # A later save point of the restarted episode stores the start's path before its own actions.
    r.after_step(actors, 0, [3, 3], 31, ended=False)
    r.after_step(actors, 0, [3, 3, 4, 4], 45, ended=False)
    assert r.archive.cells[3].path == [1, 2, 3, 3]


def test_restart_draws_and_state_round_trip():
    r = FrontierRestarts(1, prob=0.5, cell_width=10, every=1, seed=4)
    actors = Recorder()
    for t in range(1, 6):
        r.after_step(actors, 0, list(range(t)), 10 * t, ended=False)
    copy = FrontierRestarts(1, prob=0.5, cell_width=10, every=1, seed=99)
    copy.load_state(json.loads(json.dumps(r.state())))
    starts = [(r.start(actors, 0) is not None, r.path(0)) for _ in range(50)]
    assert starts == [(copy.start(actors, 0) is not None, copy.path(0)) for _ in range(50)]
    restarted = sum(s for s, _ in starts)
    assert 12 < restarted < 38  # Binomial(50, 0.5): within 3.6 standard deviations
    with pytest.raises(ValueError, match="valid choices are none, frontier, backward"):
        Config(restarts="always")


CORRIDOR = ["--env", "corridor", "--restarts", "frontier", "--restart-cell", "1", "--restart-every", "1",
            "--restart-prob", "0.5", "--learning-starts", "32", "--epsilon-schedule", "linear",
            "--epsilon-steps", "200", "--network", "small"]  # bookkeeping: the small CNN


@pytest.mark.parametrize("envs", ["1", "2"])
def test_resume_with_restarts_equals_one_go(tmp_path, envs):
    flags = [*CORRIDOR, "--num-envs", envs, "--replay", "frames", "--n-step", "2"]
    one = resumed_equals_one_go(tmp_path, [*flags, "--episodes", "100000"])
    restarted = [r for r in one if r["restarted"] == "1"]
    assert restarted and all(int(r["start_x_pos"]) >= 1 for r in restarted)
    assert any(r["restarted"] == "0" for r in one)


def test_mario_run_with_restarts_logs_its_starts_and_counts_only_from_start_wins(tmp_path):
    config = Config(restarts="frontier", restart_prob=1.0, restart_cell=16, restart_every=4, buffer_size=300,
                    network="small",
                    stall_steps=8, train_every=4, total_steps=400, episodes=10**6, seed=2,
                    run_dir=str(tmp_path / "run"))
    t = Trainer(config, tmp_path / "run", progress_bar=False)
    assert t.run().exit_code == 0
    episodes = rows(tmp_path / "run")
    starts = [int(r["start_x_pos"]) for r in episodes]
    assert starts[0] == t.level_start_x == 40  # the first episode begins at the level start
    assert any(r["restarted"] == "1" and int(r["start_x_pos"]) > 40 for r in episodes)
    from_start = [r for r in episodes if r["restarted"] == "0"]
    assert len(t.p.recent_rewards) == min(100, len(from_start))
    saved = json.loads((tmp_path / "run" / "checkpoint" / "step-0000000400" / "progress.json").read_text())
    assert saved["progress"]["restarts"]["archive"]["cells"]


@pytest.mark.parametrize("flags, message", [
    (["--restarts", "always"], "invalid choice: 'always'"),
    (["--restart-prob", "1.5"], "--restart-prob: must be in [0, 1]"),
    (["--restart-cell", "0"], "--restart-cell: must be >= 1"),
    (["--restart-every", "0"], "--restart-every: must be >= 1"),
    (["--restart-weights", "uniform"], "invalid choice: 'uniform' (choose from 'count', 'difficulty', 'failures')"),
    (["--restart-reach", "0"], "--restart-reach: must be >= 1"),
])
def test_bad_restart_flags_exit_2(tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as e:
        train(tmp_path / "run", "--env", "corridor", *flags)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_corridor_snapshot_round_trip():
    env = Corridor()
    env.reset()
    env.step(1)
    saved = env.snapshot()
    first = [env.step(1) for _ in range(2)]
    env.reset()
    obs, info = env.restore(saved)
    assert info["x_pos"] == 2
    second = [env.step(1) for _ in range(2)]
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:]


def untimed_eval(run_dir) -> list[dict]:
    with open(run_dir / "evaluations.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in ("wall_seconds", "eval_seconds")} for r in csv.DictReader(f)]


def test_mario_resume_with_every_lever_equals_one_go(tmp_path):
    """On the emulator, two environments, frontier restarts (returns from cached save states in
    one go, by replaying paths after the resume) drawn by difficulty from cells refreshed half the
    time, prioritized frame replay,
    2-step returns, the dueling head, sticky training at the frame (the paths hold packed
    delayed steps; the cached states the buttons a delay repeats) and sticky evaluations: 200 +
    resume + 200 agent steps = 400 in one go, the same episodes, params and evaluation rows."""
    flags = ["--restarts", "frontier", "--restart-prob", "1.0", "--restart-cell", "16", "--restart-every", "4",
             "--restart-weights", "difficulty", "--restart-reach", "160", "--restart-refresh", "0.5",
             "--priority", "proportional", "--priority-beta-steps", "400", "--dueling", "--num-envs", "2",
             "--replay", "frames", "--n-step", "2", "--train-every", "8", "--episodes", "100000",
             "--train-sticky", "0.25", "--train-sticky-at", "frame",
             "--eval-every", "200", "--eval-episodes", "2", "--eval-sticky", "0.25"]
    one = resumed_equals_one_go(tmp_path, flags)
    evaluated = [untimed_eval(tmp_path / d) for d in ("one", "split")]
    assert evaluated[0] == evaluated[1] and len(evaluated[0]) == 2  # at 200 (before the split's stop) and 400
    restarted = [r for r in one if r["restarted"] == "1"]
    # Every logged restarted episode ended, so each is one outcome at its start cell: won when
    # it took the flag or got 160 px past the state it began from.
    saved = json.loads((tmp_path / "one" / "checkpoint" / "step-0000000400" / "progress.json").read_text())
    cells = [c for _, c in saved["progress"]["restarts"]["archive"]["cells"]]
    won = [r for r in restarted if r["flag_get"] == "1" or int(r["max_x_pos"]) >= int(r["start_x_pos"]) + 160]
    assert sum(c["tried"] for c in cells) == len(restarted) > 0
    assert 0 < sum(c["won"] for c in cells) == len(won) < len(restarted)
    assert max(c["version"] for c in cells) > 0
    # The episodes under way executed each step delayed by the frames its own draws say (seed 1, SMALL).
    delayed = 0
    for i, episode in enumerate(saved["progress"]["envs"]):
        loops = range(200 - len(episode["actions"]), 200)  # 400 agent steps: 200 loops of 2 environments
        assert [unpack(c, 5)[1] for c in episode["actions"]] == [int(delays(1, 2 * k, 2, 0.25, 4)[i]) for k in loops]
        delayed += sum(c >= 5 for c in episode["actions"])
    assert delayed >= 1
