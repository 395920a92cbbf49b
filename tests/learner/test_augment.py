"""DrQ's random shift (jax_mario.learner.augment) on hand-made arrays."""

import jax
import jax.numpy as jnp
import numpy as np

from jax_mario.learner.augment import crop_at, random_shift, shift_offsets


def test_the_crop_of_a_known_array():
    """A 1x1x3x3 picture padded by 1 with its border, cropped at each corner and at the centre."""
    obs = jnp.arange(9, dtype=jnp.uint8).reshape(1, 1, 3, 3)
    # padded (edge): rows [0 0 1 2 2], [0 0 1 2 2], [3 3 4 5 5], [6 6 7 8 8], [6 6 7 8 8]
    cases = {(1, 1): [[0, 1, 2], [3, 4, 5], [6, 7, 8]],
             (0, 0): [[0, 0, 1], [0, 0, 1], [3, 3, 4]],
             (2, 2): [[4, 5, 5], [7, 8, 8], [7, 8, 8]],
             (0, 2): [[1, 2, 2], [1, 2, 2], [4, 5, 5]]}
    for at, expected in cases.items():
        got = crop_at(obs, jnp.array([at]), pad=1)
        np.testing.assert_array_equal(got[0, 0], expected)


def test_a_random_shift_moves_every_frame_of_a_stack_alike_and_keeps_shape_and_dtype():
    obs = jnp.asarray(np.random.default_rng(0).integers(0, 256, (16, 4, 84, 84), dtype=np.uint8))
    key = jax.random.key(3)
    out = random_shift(key, obs)
    assert out.shape == obs.shape and out.dtype == jnp.uint8
    offsets = np.asarray(shift_offsets(key, 16, 4))
    padded = np.pad(np.asarray(obs), ((0, 0), (0, 0), (4, 4), (4, 4)), mode="edge")
    for i, (r, c) in enumerate(offsets):  # numpy's own padding and slicing: an independent oracle
        np.testing.assert_array_equal(out[i], padded[i, :, r:r + 84, c:c + 84])


def test_the_offsets_cover_zero_to_twice_the_pad_and_depend_on_the_key():
    offsets = np.asarray(shift_offsets(jax.random.key(0), 4000, 4))
    assert offsets.min() == 0 and offsets.max() == 8 and set(np.unique(offsets)) == set(range(9))
    assert abs(offsets.mean() - 4) < 0.15
    assert not np.array_equal(offsets[:50], np.asarray(shift_offsets(jax.random.key(1), 4000, 4))[:50])


# -- in the update (--augment-shift) ---------------------------------------------------------


def _batch(n=8, seed=0):
    from jax_mario.replay.batch import Batch

    rng = np.random.default_rng(seed)
    return Batch(obs=rng.integers(0, 256, (n, 4, 84, 84), dtype=np.uint8),
                 action=rng.integers(0, 5, n).astype(np.int32),
                 reward=rng.normal(size=n).astype(np.float32),
                 next_obs=rng.integers(0, 256, (n, 4, 84, 84), dtype=np.uint8),
                 done=np.zeros(n, np.float32), horizon=np.ones(n, np.float32))


def test_the_update_trains_on_the_shifted_batch_drawn_from_seed_and_step():
    from jax_mario.learner.networks import FEATURES
    from jax_mario.learner.updates import augmented, create_state, update

    small = FEATURES["small"]
    plain = create_state(jax.random.key(0), 5, features=small)
    shifted = create_state(jax.random.key(0), 5, features=small, shift=4, shift_seed=7)
    batch = _batch()
    assert augmented(plain, batch) is batch  # off: the batch itself
    got = augmented(shifted, batch)
    online, target = jax.random.split(jax.random.fold_in(jax.random.key(7), 0))
    np.testing.assert_array_equal(got.obs, random_shift(online, jnp.asarray(batch.obs), 4))
    np.testing.assert_array_equal(got.next_obs, random_shift(target, jnp.asarray(batch.next_obs), 4))
    np.testing.assert_array_equal(got.action, batch.action)
    # The update is the plain update of the shifted batch, and the next update draws new shifts.
    by_hand, _ = update(plain, got._replace(obs=np.asarray(got.obs), next_obs=np.asarray(got.next_obs)))
    one, _ = update(shifted, batch)
    for a, b in zip(jax.tree.leaves(one.params), jax.tree.leaves(by_hand.params)):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)
    again = augmented(one, batch)
    assert not np.array_equal(again.obs, got.obs)


def test_a_run_with_the_shift_resumes_exactly(tmp_path):
    from runs import resumed_equals_one_go

    # The shift lives in the update: the corridor's frames exercise it as Mario's would, without an emulator.
    resumed_equals_one_go(tmp_path, ["--env", "corridor", "--augment-shift", "4"], total=240)


def test_a_negative_shift_is_refused_in_one_line(capsys):
    import pytest

    from jax_mario.cli.train import train_main

    with pytest.raises(SystemExit) as e:
        train_main(["--augment-shift", "-1"])
    assert e.value.code == 2
    assert "invalid --augment-shift: must be >= 0" in capsys.readouterr().err
