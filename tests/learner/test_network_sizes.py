"""The Q-network's sizes (``--network``): the Nature CNN of the paper, and a small one for the tests
whose point is bookkeeping; a params file says which it is, and loads only as what it is."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jax_mario.learner.networks import (
    FEATURES,
    NATURE,
    Head,
    head_of,
    init_params,
    num_params,
    q_network,
)
from jax_mario.learner.updates import create_state
from jax_mario.storage.checkpoint import load_params, save_params
from jax_mario.storage.files import FileError


def test_the_sizes_by_hand():
    """Conv 8x8/4, 4x4/2, 3x3/1 on 84x84 leave 7x7 maps: the small head's count, layer by layer."""
    c1, c2, c3, hidden = FEATURES["small"]
    convs = (8 * 8 * 4 + 1) * c1 + (4 * 4 * c1 + 1) * c2 + (3 * 3 * c2 + 1) * c3
    dense = (7 * 7 * c3 + 1) * hidden + (hidden + 1) * 5
    assert num_params(init_params(jax.random.key(0), 5, features=FEATURES["small"])) == convs + dense == 14_873
    assert FEATURES["nature"] == NATURE == (32, 64, 64, 512)
    # The paper's, unchanged; counted on shapes alone (jax.eval_shape: nothing is computed or compiled).
    assert num_params(jax.eval_shape(lambda: init_params(jax.random.key(0), 5))) == 1_686_693


@pytest.mark.parametrize("dueling", [False, True])
def test_a_params_pytree_says_its_size(dueling):
    small = FEATURES["small"]
    assert head_of(init_params(jax.random.key(0), 3, dueling=dueling, features=small)) == Head(3, dueling, small)
    assert head_of(jax.eval_shape(lambda: init_params(jax.random.key(0), 3, dueling=dueling))) == \
        Head(3, dueling, NATURE)
    state = create_state(jax.random.key(1), 3, dueling=dueling, features=small)
    assert state.apply_fn == q_network(3, dueling, small).apply != q_network(3, dueling).apply
    obs = jnp.zeros((2, 4, 84, 84), jnp.uint8)
    assert state.apply_fn(state.params, obs).shape == (2, 3)


def test_a_small_params_file_loads_as_small_and_plays_the_same(tmp_path):
    params = init_params(jax.random.key(2), 5, features=FEATURES["small"])
    save_params(tmp_path / "small.msgpack", params)
    loaded = load_params(tmp_path / "small.msgpack", 5, dueling=False)
    assert head_of(loaded) == Head(5, False, FEATURES["small"])
    obs = np.random.default_rng(0).integers(0, 255, (3, 4, 84, 84), dtype=np.uint8)
    net = q_network(5, False, FEATURES["small"])
    np.testing.assert_array_equal(net.apply(loaded, obs), net.apply(params, obs))


def test_a_truncated_network_is_a_one_line_error(tmp_path):
    params = init_params(jax.random.key(2), 5, features=FEATURES["small"])
    del params["params"]["Conv_2"]
    save_params(tmp_path / "broken.msgpack", params)
    with pytest.raises(FileError, match="does not hold Q-network params"):
        load_params(tmp_path / "broken.msgpack")
