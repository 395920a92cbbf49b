"""bench.py demo-share: the share DQfD's priority bonus would give a run's demonstration, by hand and
against an independent oracle (rlax's double Q-learning TD error) on a trained corridor run."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import rlax
from runs import corridor

from jax_mario.bench.demo_share import bonus_share, measure
from jax_mario.cli.bench import main as bench_main
from jax_mario.cli.train import train_main
from jax_mario.storage import checkpoint, rundir
from jax_mario.training.agent import make_learner
from jax_mario.training.build import (
    demo_cache,
    make_demo,
    make_environment,
    make_replay,
)

CORRIDOR = corridor(3, "--variant", "ddqn")


def test_bonus_share_by_hand():
    # Leaves are p^alpha already: their sum is 2. The demonstration: (0 + 1)^0.5 + (1 + 1)^0.5.
    assert bonus_share([0.5, 0.5, 1.0], [0.0, 1.0], alpha=0.5) == pytest.approx((1 + 2**0.5) / (3 + 2**0.5))
    assert bonus_share([3.0], [2.0], alpha=1.0, bonus=0.0) == pytest.approx(2 / 5)
    assert bonus_share(np.zeros(10), [0.1], alpha=0.6) == 1.0  # an agent with no priority left


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("share") / "run"
    assert train_main([*CORRIDOR, "--demo", "search", "--demo-share", "0.25", "--priority", "proportional",
                       "--run-dir", str(run), "--total-steps", "200"]) == 0
    return run


def test_the_measure_against_the_checkpoint_and_an_rlax_oracle(demo_run):
    res = measure(demo_run)
    config = rundir.read_config(demo_run)
    # Rebuild what the run left, independently of measure(): the checkpoint's learner and tree.
    env = make_environment(config)
    n, shape = int(env.action_space.n), env.observation_space.shape
    env.close()
    replay = make_replay(config, shape, make_demo(config, demo_cache(demo_run), lambda m: None))
    state = checkpoint.load_checkpoint(demo_run, make_learner(config, jax.random.key(0), n), replay)["learner"]
    store = replay.store
    b = store.gather(np.arange(len(store)))
    q_tm1, q_t_online = state.apply_fn(state.params, b.obs), state.apply_fn(state.params, b.next_obs)
    q_t_target = state.apply_fn(state.target_params, b.next_obs)
    discount = (config.gamma ** b.horizon) * (1 - b.done)
    td = jax.vmap(rlax.double_q_learning)(q_tm1, jnp.asarray(b.action), jnp.asarray(b.reward),
                                          jnp.asarray(discount, jnp.float32), q_t_target, q_t_online)
    td = np.abs(np.asarray(td, np.float64))
    assert res["agent_steps"] == 200 and res["demo_transitions"] == len(store) > 0
    assert res["agent_transitions"] == len(replay.agent)
    np.testing.assert_allclose(res["demo_abs_td_mean"], td.mean(), rtol=1e-4)
    leaves = replay.agent.tree.leaves()[:len(replay.agent)]
    expected = ((td + 1.0) ** 0.6).sum() / (((td + 1.0) ** 0.6).sum() + leaves.sum())
    assert res["bonus_share"] == pytest.approx(expected, rel=1e-4)
    assert res["fixed_share"] == 0.25 and res["ratio"] == pytest.approx(expected / 0.25, rel=1e-4)


def test_the_command_prints_json_and_refuses_runs_without_a_demonstration(demo_run, tmp_path, capsys):
    assert bench_main(["demo-share", str(demo_run), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 0 < out["bonus_share"] < 1 and out["demo_transitions"] > 0
    plain = tmp_path / "plain"
    assert train_main([*CORRIDOR, "--run-dir", str(plain), "--total-steps", "40"]) == 0
    capsys.readouterr()
    assert bench_main(["demo-share", str(plain)]) == 1
    err = capsys.readouterr().err
    assert "needs a demonstration and prioritized replay" in err and err.count("\n") == 1
    assert bench_main(["demo-share", str(tmp_path / "nothing")]) == 1
    assert capsys.readouterr().err.startswith("error: ")
    with pytest.raises(SystemExit) as e:
        bench_main(["demo-share", str(demo_run), "--bonus", "-1"])
    assert e.value.code == 2 and "--bonus" in capsys.readouterr().err
