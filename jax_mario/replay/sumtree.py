"""A sum tree: the data structure behind proportional prioritized replay (Schaul et al. 2016, Appendix B.2.1).

Leaf i holds a non-negative value (the priority p_i^alpha of transition i); every inner
node holds the sum of its two children, so the root is the total and a prefix sum can
be searched from the root down in log2(capacity) steps. Every operation is vectorised
over a batch: one numpy pass per tree level, never a Python loop over samples.

The array layout is the usual heap: node 1 is the root, node k has children 2k and
2k + 1, and the leaves are nodes P..2P - 1 for P the capacity rounded up to a power of
two. The padding leaves stay 0, so they are never found. Inner nodes are always
recomputed as left + right from their children, never adjusted by a difference, so they
are a pure function of the leaves: a tree rebuilt from saved leaves is bit-identical.
"""

from __future__ import annotations

import numpy as np


def _padded(capacity: int) -> int:
    """The number of leaves: ``capacity`` rounded up to a power of two (at least 1)."""
    return 1 << max(0, int(capacity - 1).bit_length())


def last_writes(indices: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(indices, values)`` with each repeated index kept once, with its last value.

    numpy does not promise which of several writes to one element of a fancy-indexed
    assignment wins, so "last write wins" is made explicit here.
    """
    reverse = indices[::-1]
    unique, first_in_reverse = np.unique(reverse, return_index=True)
    return unique, values[::-1][first_in_reverse]


class SumTree:
    """``capacity`` non-negative leaves with their sum and prefix-sum search."""

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f"invalid sum tree capacity {capacity}: must be >= 1")
        self.capacity = int(capacity)
        self.leaves_start = _padded(self.capacity)
        self.depth = self.leaves_start.bit_length() - 1  # levels below the root
        self.nodes = np.zeros(2 * self.leaves_start, np.float64)  # nodes[0] is unused

    @property
    def nbytes(self) -> int:
        return self.nodes.nbytes

    def leaves(self) -> np.ndarray:
        """The ``capacity`` leaf values (a view): what a checkpoint saves."""
        return self.nodes[self.leaves_start:self.leaves_start + self.capacity]

    def total(self) -> float:
        """The sum of all leaves (the root)."""
        return float(self.nodes[1])

    def get(self, indices) -> np.ndarray:
        """The leaf values at ``indices``."""
        return self.nodes[self.leaves_start + self._check_indices(indices)]

    def set(self, indices, values) -> None:
        """Write ``values`` to the leaves ``indices`` (a repeated index: the last write wins), then
        recompute the inner nodes above them, one level at a time."""
        indices = self._check_indices(indices)
        values = np.broadcast_to(np.asarray(values, np.float64), indices.shape)
        bad = ~(np.isfinite(values) & (values >= 0))  # NaN fails both comparisons
        if bad.any():
            raise ValueError(f"sum tree values must be finite and >= 0, got {values[bad][:3].tolist()}")
        if indices.size == 0:
            return
        if indices.size == 1:  # one new transition an agent step: scalar steps beat numpy's per-call cost
            node = int(indices[0]) + self.leaves_start
            self.nodes[node] = values[0]
            while node > 1:
                node >>= 1
                self.nodes[node] = self.nodes[2 * node] + self.nodes[2 * node + 1]
            return
        indices, values = last_writes(indices, values)
        nodes = indices + self.leaves_start
        self.nodes[nodes] = values
        for _ in range(self.depth):
            # Repeated parents are assigned the same sum twice: harmless, and cheaper than np.unique.
            nodes = nodes >> 1
            self.nodes[nodes] = self.nodes[2 * nodes] + self.nodes[2 * nodes + 1]

    def load(self, leaves: np.ndarray) -> None:
        """Replace every leaf by ``leaves`` (``capacity`` values) and rebuild the sums bottom up."""
        leaves = np.asarray(leaves)
        if leaves.shape != (self.capacity,) or leaves.dtype != np.float64:
            raise ValueError(f"sum tree leaves hold {leaves.dtype}{list(leaves.shape)}, expected "
                             f"float64[{self.capacity}]")
        if not np.all(np.isfinite(leaves) & (leaves >= 0)):
            raise ValueError("sum tree leaves must be finite and >= 0")
        self.nodes[:] = 0.0
        self.nodes[self.leaves_start:self.leaves_start + self.capacity] = leaves
        # The same additions as set() makes, so the sums are bit-identical to an incremental build.
        for level in range(self.depth - 1, -1, -1):
            lo, hi = 1 << level, 2 << level
            self.nodes[lo:hi] = self.nodes[2 * lo:2 * hi:2] + self.nodes[2 * lo + 1:2 * hi:2]

    def find(self, prefix_sums) -> np.ndarray:
        """For each u, the leaf i with sum_{j<i} v_j <= u < sum_{j<=i} v_j (int64, same shape as u).

        One step down per level for the whole batch. Rounding can leave u at or past the
        total, or a child's sum a hair short: a step goes right only into a subtree with a
        positive sum, so the leaf found always has a positive value and lies below
        ``capacity`` (u past the total finds the last positive leaf).
        """
        if not self.nodes[1] > 0:
            raise ValueError("cannot search a sum tree whose total is 0")
        u = np.maximum(np.asarray(prefix_sums, np.float64), 0.0)
        node = np.ones(u.shape, np.int64)
        for _ in range(self.depth):
            left = self.nodes[2 * node]
            right_positive = self.nodes[2 * node + 1] > 0
            go_right = (u >= left) & right_positive
            u = np.where(go_right, u - left, u)
            node = 2 * node + go_right
        return node - self.leaves_start

    def _check_indices(self, indices) -> np.ndarray:
        indices = np.atleast_1d(np.asarray(indices, np.int64))
        if indices.size and (indices.min() < 0 or indices.max() >= self.capacity):
            raise IndexError(f"sum tree index out of range [0, {self.capacity}): {indices.min()}..{indices.max()}")
        return indices
