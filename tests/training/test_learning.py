"""It learns: each variant, through the training program, solves the pixel corridor.

The corridor (jax_mario.envs.corridor) has the same (4, 84, 84) uint8 observations as Mario
and an exactly known optimum (return 1); a myopic policy takes the 0.1 bait next to
the start and a random walk scores about 0.3. The same Config, replay and loop as
`bin/train.py --env corridor`, 1,000 agent steps, one update per 2 of them (400 updates; the
runs with prioritized replay one per 4, 201 updates).

Every test first checks that the untrained greedy policy takes the bait, so that only learning
can pass it: at seed 0 the untrained network already walks right (both sizes), and a test there
could not fail. Seed 5 with the small network (`--network small`): on the family-23 EPYC every run
here learned on seeds 2 and 5, and the plain variants and prioritized replay on each of seeds 0-5,
~7 s a run; on a family-26 EPYC (AVX-512) DQN at seed 2 ended greedy at 0 while seeds 1, 3, 5 and 7
learned with every variant. XLA's CPU code differs between processors, so a seed fixes a run on one
CPU, and a learning test needs a seed that learns on each. The paper's CNN learns it too, seed 1
(ddqn and dqn learned on seeds 1 and 3), ~35 s.

Paths proven equal to one of these elsewhere do not get a run of their own: K updates in one
scanned call equal K sequential ones (test_learner.py::test_update_many_equals_sequential_updates),
and with two environments the sequential and overlapped loops differ only in which params act
(test_loop.py). The dueling head learns here with every other lever on.
"""

import pytest

from jax_mario.config import Config
from jax_mario.envs.corridor import ACTIONS, BAIT, OPTIMAL_RETURN
from jax_mario.playback.episodes import evaluate
from jax_mario.storage.checkpoint import load_params
from jax_mario.training.agent import initial_params
from jax_mario.training.build import make_environment
from jax_mario.training.trainer import Trainer

STEPS = 1000
# Prioritized replay (Schaul et al. 2016) with one update per 4 agent steps: 201 updates, and it learns.
PRIORITIZED = {"priority": "proportional", "train_every": 4}


def corridor_config(variant, run_dir) -> Config:
    return Config(env="corridor", variant=variant, total_steps=STEPS, buffer_size=5000, learning_starts=200,
                  target_every=50, train_every=2, epsilon_schedule="linear", epsilon_steps=STEPS // 2, epsilon_end=0.05,
                  seed=5, network="small", run_dir=str(run_dir), checkpoint_every=10**6)


def greedy_return(config: Config, params) -> float:
    """The corridor is deterministic: one greedy episode is the greedy return."""
    return evaluate(make_environment(config), params, episodes=1, epsilon=0.0)["mean_reward"]


def learns(config: Config, run_dir):
    """Train ``config`` into ``run_dir`` and assert that the greedy policy went from the bait
    (untrained) to at least 0.9 of the optimum; the Trainer, for further checks."""
    assert greedy_return(config, initial_params(config, num_actions=2)) == BAIT  # only learning can pass
    t = Trainer(config, run_dir, progress_bar=False)
    assert t.run().exit_code == 0
    params = load_params(run_dir / "params.msgpack", num_actions=2, dueling=config.dueling)
    assert greedy_return(config, params) >= 0.9 * OPTIMAL_RETURN
    return t


@pytest.fixture(scope="module")
def random_return():
    return evaluate(make_environment(Config(env="corridor")), None, episodes=300, seed=0)["mean_reward"]


def play(action: int) -> float:
    """The return of always taking ``action`` on the corridor."""
    env, total, done = make_environment(Config(env="corridor")), 0.0, False
    env.reset(seed=0)
    while not done:
        _, reward, terminated, truncated, _ = env.step(action)
        total, done = total + reward, terminated or truncated
    return total


def test_the_corridor_defeats_random_and_myopic_play(random_return):
    """Always right is optimal (1), always left (myopic: the bait one move away) scores 0.1, and a
    random walk about 1/5 + 4/5 * 0.1 = 0.28 (corridor.py's docstring; 300 episodes, ~0.02 standard
    error): a test that passes at 0.9 of the optimum learned more than either."""
    assert (play(ACTIONS.index("right")), play(ACTIONS.index("left"))) == (OPTIMAL_RETURN, BAIT)
    assert abs(random_return - 0.28) < 0.08 and random_return < 0.5 * OPTIMAL_RETURN


@pytest.mark.parametrize("variant", ["dqn", "dqn-target", "ddqn"])
def test_each_variant_learns_the_corridor(variant, tmp_path):
    learns(corridor_config(variant, tmp_path), tmp_path)


def test_the_papers_cnn_learns_the_corridor(tmp_path):
    """The Nature CNN (Mnih et al. 2015) the paper trains, with double Q-learning (its seed 0
    untrained walks right, so seed 1)."""
    learns(corridor_config("ddqn", tmp_path).replace(network="nature", seed=1), tmp_path)


@pytest.mark.parametrize("replay", ["stacks", "frames"])
def test_prioritized_replay_learns_the_corridor(tmp_path, replay):
    """--priority proportional (Schaul et al. 2016), either layout; one update per 4 agent steps
    (201 updates) keeps the test short, and still learns."""
    learns(corridor_config("ddqn", tmp_path).replace(replay=replay, **PRIORITIZED), tmp_path)


def test_two_environments_learn_with_the_overlapped_loop(tmp_path):
    """The same 1,000 agent steps from two environments (500 each), acting while the update runs,
    learn the corridor too."""
    learns(corridor_config("ddqn", tmp_path).replace(num_envs=2, loop="overlapped"), tmp_path)


def test_all_levers_together_learn_the_corridor(tmp_path):
    """The flag preset's levers at once: frontier restarts (here cells of one corridor cell, a
    save point every step), prioritized replay and the dueling head. Evaluation starts at the
    corridor's start, as every evaluation does."""
    config = corridor_config("ddqn", tmp_path).replace(
        restarts="frontier", restart_prob=0.5, restart_cell=1, restart_every=1, dueling=True, **PRIORITIZED)
    t = learns(config, tmp_path)
    assert len(t.restarts.archive) >= 2  # cells were archived, and episodes began from them


def test_the_demonstration_levers_learn_the_corridor(tmp_path):
    """The demo preset's levers on the corridor: its shortest path as the demonstration, in a quarter
    of every batch, the margin loss, pre-training and the backward curriculum (from one move before
    the goal, back a move at a time); the curriculum reaches the corridor's start."""
    config = corridor_config("ddqn", tmp_path).replace(
        demo="search", restarts="backward", restart_prob=0.5, backward_first=1, backward_stride=1,
        backward_window=3, demo_pretrain=50, dueling=True, **PRIORITIZED)
    t = learns(config, tmp_path)
    assert t.restarts.moves == [2, 1, 0]  # the corridor's demonstration is 4 moves: 3, then back to the start
