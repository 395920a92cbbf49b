"""Parallel actors step exactly as separate environments do."""

import functools

import numpy as np
import pytest

from jax_mario.envs.actors import make_actors
from jax_mario.envs.mario import make_env


@pytest.mark.parametrize("kind", ["threads", "processes"])
def test_actors_match_single_environments(kind):
    actions = np.random.default_rng(0).integers(5, size=(120, 2))
    actors = make_actors(kind, functools.partial(make_env, stall_steps=6), 2)
    try:
        obs = actors.reset(seed=0)
        envs = [make_env(stall_steps=6) for _ in range(2)]
        expected = np.stack([env.reset(seed=i)[0] for i, env in enumerate(envs)])
        np.testing.assert_array_equal(obs, expected)
        ends = 0
        for row in actions:
            next_obs, obs, rewards, term, trunc, infos = actors.step(row)
            for i, env in enumerate(envs):
                o, r, te, tr, info = env.step(int(row[i]))
                np.testing.assert_array_equal(next_obs[i], o)
                assert (rewards[i], term[i], trunc[i], infos[i]["x_pos"]) == (r, te, tr, info["x_pos"])
                if te or tr:
                    o = env.reset()[0]
                    ends += 1
                np.testing.assert_array_equal(obs[i], o)  # reset at once after an episode ends
        assert ends >= 2
    finally:
        actors.close()
