"""The sum tree of prioritized replay (Schaul et al. 2016, Appendix B.2.1), against hand-computed sums and searches."""

import numpy as np
import pytest

from jax_mario.replay.sumtree import SumTree, last_writes


def tree(values) -> SumTree:
    t = SumTree(len(values))
    t.set(np.arange(len(values)), values)
    return t


def test_a_non_power_of_two_capacity_is_padded_with_zero_leaves():
    t = tree([1.0, 0.0, 2.0, 3.0, 0.5])  # 5 leaves padded to 8
    assert (t.leaves_start, t.depth) == (8, 3)
    # By hand: leaves 1 0 2 3 .5 0 0 0; pairs 1 5 .5 0; quads 6 .5; root 6.5.
    np.testing.assert_array_equal(t.nodes[1:8], [6.5, 6.0, 0.5, 1.0, 5.0, 0.5, 0.0])
    assert t.total() == 6.5
    np.testing.assert_array_equal(t.get([4, 0, 1]), [0.5, 1.0, 0.0])
    np.testing.assert_array_equal(t.leaves(), [1.0, 0.0, 2.0, 3.0, 0.5])
    assert SumTree(1).leaves_start == 1 and SumTree(1).depth == 0


def test_find_by_hand_boundaries_included():
    t = tree([1.0, 0.0, 2.0, 3.0, 0.5])
    # Leaf 0 holds [0, 1), leaf 1 nothing, leaf 2 [1, 3), leaf 3 [3, 6), leaf 4 [6, 6.5).
    u = [0.0, 0.5, 1.0, 2.999, 3.0, 5.5, 6.0, 6.49]
    np.testing.assert_array_equal(t.find(u), [0, 0, 2, 2, 3, 3, 4, 4])
    # At or past the total (rounding in a caller's arithmetic), and below 0: the last and the
    # first positive leaves, never a zero leaf nor a padding leaf beyond the capacity.
    np.testing.assert_array_equal(t.find([6.5, 7.0, 1e9, -1.0]), [4, 4, 4, 0])
    assert t.find(np.array([[0.2, 3.5]])).shape == (1, 2)


def test_find_never_returns_a_zero_leaf_at_the_right_end():
    t = tree([1.0, 2.0, 0.0, 0.0, 0.0])  # the zeros fill the right half and the padding
    np.testing.assert_array_equal(t.find([2.9999, 3.0, 3.0 + 1e-12, np.nextafter(3.0, 4.0)]), [1, 1, 1, 1])
    one = tree([0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(one.find([0.0, 2.0, 4.0, 5.0]), [3, 3, 3, 3])
    assert SumTree(1).capacity == 1 and tree([0.25]).find([0.1, 0.3]).tolist() == [0, 0]


def test_find_matches_a_cumulative_sum_search():
    """Integer leaves make every sum exact, so the tree must agree with searchsorted exactly:
    leaf i for sum_{<i} <= u < sum_{<=i} is the number of prefix sums <= u."""
    r = np.random.default_rng(0)
    for capacity in (1, 2, 3, 7, 100, 1000):
        values = r.integers(0, 4, capacity).astype(float)
        values[r.integers(capacity)] = 1.0  # never all zero
        t = tree(values)
        cumsum = np.cumsum(values)
        u = np.concatenate([r.random(500) * cumsum[-1], np.arange(int(cumsum[-1]))])  # boundaries too
        np.testing.assert_array_equal(t.find(u), np.searchsorted(cumsum, u, side="right"))
        assert (values[t.find(u)] > 0).all()


def test_set_recomputes_the_sums_and_the_last_write_wins():
    t = tree([1.0, 2.0, 3.0])
    t.set([1, 1, 1], [5.0, 6.0, 7.0])
    np.testing.assert_array_equal(t.leaves(), [1.0, 7.0, 3.0])
    assert t.total() == 11.0
    t.set([2, 0, 2], [0.5, 4.0, 0.25])
    np.testing.assert_array_equal(t.leaves(), [4.0, 7.0, 0.25])
    assert t.total() == 11.25
    t.set(1, 0.0)  # a scalar index
    assert t.total() == 4.25 and t.find([4.1]).tolist() == [2]
    idx, values = last_writes(np.array([3, 1, 3, 2, 1]), np.array([10.0, 20.0, 30.0, 40.0, 50.0]))
    assert dict(zip(idx.tolist(), values.tolist())) == {1: 50.0, 2: 40.0, 3: 30.0}


def test_a_tree_rebuilt_from_its_leaves_is_bit_identical():
    """Sums are always left + right, never patched by differences, so saved leaves give the same tree."""
    r = np.random.default_rng(1)
    t = SumTree(1000)
    for _ in range(300):
        n = int(r.integers(1, 40))
        t.set(r.integers(0, 1000, n), r.random(n) ** 3 * 10)
    rebuilt = SumTree(1000)
    rebuilt.load(t.leaves().copy())
    np.testing.assert_array_equal(rebuilt.nodes, t.nodes)
    u = r.random(64) * t.total()
    np.testing.assert_array_equal(rebuilt.find(u), t.find(u))


def test_invalid_values_and_indices_are_refused():
    t = tree([1.0, 2.0, 3.0])
    for bad in (np.nan, -1.0, np.inf):
        with pytest.raises(ValueError, match="finite and >= 0"):
            t.set([0, 1], [1.0, bad])
    np.testing.assert_array_equal(t.leaves(), [1.0, 2.0, 3.0])  # nothing written
    with pytest.raises(IndexError):
        t.set([3], [1.0])
    with pytest.raises(IndexError):
        t.get([-1])
    with pytest.raises(ValueError, match="total is 0"):
        SumTree(4).find([0.0])
    with pytest.raises(ValueError, match="float64\\[3\\]"):
        t.load(np.ones(4))
    with pytest.raises(ValueError, match="finite"):
        t.load(np.array([1.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match=">= 1"):
        SumTree(0)
