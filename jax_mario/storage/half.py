"""Params at half precision: a shipped agent in half the bytes (issue 39's ``models/`` under 60 MB).

``bin/export.py --float16`` writes every float32 array of the params as float16 (IEEE half: 11
significant bits, relative error under 2^-11); :func:`widen` casts them back to float32 when they
are read, so every command plays them with the network it always runs. Whether an agent still
plays its own greedy path is a measurement, not a given: tests/storage/test_half.py plays 1-4's at both.
"""

from __future__ import annotations

import jax
import numpy as np


def to_half(params) -> dict:
    """Every float32 array of ``params`` as float16 numpy; other arrays as they are."""
    return jax.tree.map(lambda x: np.asarray(x).astype(np.float16) if np.asarray(x).dtype == np.float32 else x, params)


def widen(params) -> dict:
    """Every float16 array of ``params`` as float32 (the network's dtype); other arrays as they are."""
    return jax.tree.map(lambda x: np.asarray(x).astype(np.float32) if np.asarray(x).dtype == np.float16 else x, params)


def is_half(params) -> bool:
    """Whether ``params`` hold float16 arrays (a ``--float16`` export)."""
    return any(np.asarray(x).dtype == np.float16 for x in jax.tree.leaves(params))
