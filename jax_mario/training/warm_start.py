"""A run that starts from a trained agent's params (``--init-params FILE``): a fine-tune.

The online, target and averaged params start as the file's, where a fresh run draws them from
its seed; Adam's moments, the replay memory, the restarts' archive and the exploration schedule
start as any run's. This is how a policy that already clears the level can spend a run on a
harder game (sticky actions, Machado et al. 2018) or on its walls, instead of rediscovering the
level first: Go-Explore's robustification (Ecoffet et al. 2021) likewise trains an agent further
under the conditions it must hold up in. Only a new run reads the file; a resumed one has it in
its checkpoint, so moving the file afterwards loses nothing.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from jax_mario.config import Config
from jax_mario.learner.networks import FEATURES, head_of, stacked_members
from jax_mario.storage.checkpoint import load_params
from jax_mario.storage.files import FileError


def file_digest(path: Path) -> str:
    """The sha256 of the file's bytes, which config.json records: which params the run began from."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_init_params(config: Config, num_actions: int):
    """The params ``config.init_params`` holds, checked against the network ``config`` trains.

    FileError, one line, for a missing file, a file of other params, a snapshot ensemble (a stack
    of K networks is no starting point for one) or another head, action count or network size."""
    path = Path(config.init_params)
    if not path.is_file():
        raise FileError(f"--init-params {path}: no such file (give a params .msgpack, e.g. a run's clear.msgpack)")
    params = load_params(path, num_actions, config.dueling)
    if stacked_members(params):
        raise FileError(f"--init-params {path}: holds a snapshot ensemble; give one agent's params")
    features = head_of(params).features
    if tuple(features) != tuple(FEATURES[config.network]):
        network = next((name for name, f in FEATURES.items() if tuple(f) == tuple(features)), str(features))
        raise FileError(f"--init-params {path}: params of the {network!r} network, but the run trains "
                        f"--network {config.network}")
    return params


def warm_started(learner, params):
    """``learner`` with ``params`` as its online, target and averaged params (its step, Adam's moments
    and everything else as they were: a fresh learner's, zero)."""
    average = params if learner.average_params is not None else None
    return learner.replace(params=params, target_params=params, average_params=average)
