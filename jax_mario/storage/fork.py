"""A run forked from another's checkpoint (``bin/train.py --fork RUN_DIR --run-dir NEW``): a new run
directory that goes on from the source's newest checkpoint (its replay buffer, Adam moments, target
network, counters and episodes under way) with some training settings changed, the source untouched.

A fine-tune (``--init-params``) keeps only the params: a fresh buffer and optimiser, which cost the
shipped agent most of its skill for ~100,000 agent steps (docs/results.md, 2026-12-25). A fork is the
curriculum step that keeps everything else: the same run, from step N on, under sticky actions (Machado
et al. 2018) or another exploration, so that the change is the only difference from resuming it.

Host-side: no JAX. The checkpoint's chunks and kept snapshots are hard links where the two directories
share a file system (every such file is written once, through a temporary name, and never opened for
writing again), the rest copies.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from jax_mario.config import Config, config_differences
from jax_mario.storage import rundir
from jax_mario.storage.chunkstore import saved_anything
from jax_mario.storage.files import FileError

# Settings a fork may change: none alters an array's shape, the replay's contents or the restarts' archive,
# so the checkpoint restores into the new config as into the old one.
FORKABLE = frozenset({
    "total_steps", "episodes",  # the budget
    "epsilon_schedule", "epsilon_start", "epsilon_end", "epsilon_decay", "epsilon_steps",  # exploration
    "train_sticky", "train_sticky_at", "target_epsilon", "lr", "restart_prob",  # what training plays and learns
    "eval_every", "eval_episodes", "eval_epsilon", "eval_sticky", "keep_clears", "keep_evals", "checkpoint_every",
})
LINKED = ("checkpoint", "snapshots")  # written once per file, by rename: safe to share


def check_changes(changes: dict) -> None:
    """ValueError naming the first setting a fork may not change, and those it may."""
    refused = sorted(set(changes) - FORKABLE)
    if refused:
        flags = ", ".join("--" + k.replace("_", "-") for k in refused)
        valid = ", ".join("--" + k.replace("_", "-") for k in sorted(FORKABLE))
        raise ValueError(f"with --fork only training settings may change, not {flags} (valid: {valid})")


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:  # another file system, or links not allowed: a copy
        shutil.copy2(src, dst)


def fork_run(source: Path, dest: Path, changes: dict) -> Config:
    """Make ``dest`` a fork of ``source``'s newest checkpoint with ``changes`` (FORKABLE settings) applied; the
    new Config. config.json records ``forked_from``: the source, its agent step and the settings changed.
    FileError for a source without a checkpoint or a ``dest`` that exists; ValueError for a change not allowed."""
    check_changes(changes)
    source, dest = Path(source), Path(dest)
    old = rundir.read_config(source)
    meta = rundir.checkpoint_meta(source)
    if meta is None or not saved_anything(source / "checkpoint"):
        raise FileError(f"{source}: no checkpoint to fork from (a run saves one every checkpoint_every agent steps)")
    if dest.exists():
        raise FileError(f"{dest} already exists: a fork needs a new --run-dir")
    new = old.continued(run_dir=str(dest), **changes)
    record = json.loads((source / "config.json").read_text())
    tmp = dest.with_name(dest.name + ".forking")
    shutil.rmtree(tmp, ignore_errors=True)  # a fork killed half-way
    tmp.mkdir(parents=True)
    for entry in source.iterdir():
        if entry.is_dir():
            copy = _link_or_copy if entry.name in LINKED else shutil.copy2
            shutil.copytree(entry, tmp / entry.name, copy_function=copy)
        elif entry.name != "config.json":
            shutil.copy2(entry, tmp / entry.name)
    forked = {"run_dir": str(source), "agent_steps": int(meta["step"]),
              "changed": {k: [getattr(old, k), getattr(new, k)] for k in sorted(changes)
                          if getattr(old, k) != getattr(new, k)},
              "source_git_commit": record.get("git_commit")}
    extra = {k: v for k, v in record.items() if k not in ("config", "preset", "versions", "git_commit", "device")}
    rundir.write_config(tmp, new, record.get("preset"), {**extra, "forked_from": forked})
    os.replace(tmp, dest)  # the fork appears whole or not at all
    return new


def fork_differences(run_dir: Path) -> list[str]:
    """The names of the settings a forked run changed from its source, [] for a run that is not one."""
    record = json.loads((Path(run_dir) / "config.json").read_text())
    forked = record.get("forked_from")
    if not forked:
        return []
    source = Config.from_dict({**record["config"], **{k: v[0] for k, v in forked["changed"].items()}})
    return config_differences(source, Config.from_dict(record["config"]), ignore=("run_dir",))
