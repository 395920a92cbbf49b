"""Named presets: sets of train.py settings that go together, chosen with ``--preset NAME``.

A preset is a dict of :class:`jax_mario.config.Config` overrides, every key a train.py
flag. Flags given explicitly on the command line win over the preset's values; the
preset's name is recorded in the run's config.json (key ``preset``).
"""

from __future__ import annotations

PRESETS: dict[str, dict] = {
    # Every lever beyond the paper at once, aimed at reaching the flag of 1-1 on a small budget.
    "flag": {
        "dueling": True,               # separate V and A streams: states matter more than the action gap here
        "priority": "proportional",    # replay the rare surprising transitions (deaths, new ground) more often
        "restarts": "frontier",        # start episodes from archived states further in: see the level's end
        "restart_prob": 0.5,           # half the episodes still begin at the level start, the ones that count
        "restart_weights": "failures", # start just before where from-start episodes fail now (Salimans & Chen
                                       # 2018): beat the count weights on seed 1 at 300k (docs/results.md)
        "n_step": 3,                   # 3-step returns carry the x-progress reward back faster
        "train_every": 4,              # one update per 4 agent steps, as Mnih et al. (the paper: 1)
        "epsilon_schedule": "linear",  # explore over a fixed number of agent steps, not ~400 updates
        "epsilon_end": 0.05,           # keep some exploration after the decay, as Mnih et al.
        "epsilon_steps": 100_000,      # a fixed decay, so a run's schedule does not depend on its budget
        "target_every": 500,           # updates, = 2,000 agent steps at train_every 4
        "learning_starts": 2000,       # a first buffer of varied episodes before the first update
        "stall_steps": 100,            # end episodes stuck in front of a pipe after 100 steps
        "buffer_size": 100_000,        # a longer memory, so early obstacles are not forgotten
        "replay": "frames",            # each frame once: 100,000 transitions in 0.75 GB instead of 5.6 GB
        "num_envs": 2,                 # two emulators, one per core, one batched forward pass
        "loop": "overlapped",          # act while the update runs (acting lags one update call)
        "eval_every": 10_000,          # a greedy and 10 epsilon-0.02 episodes every 10k steps: the skill curve
    },
}

# The flag preset robustifying the search's path (Go-Explore's second phase): DQfD's demonstration
# store and large-margin loss (Hester et al. 2018), Salimans & Chen's (2018) backward curriculum.
# A demonstration changes the problem: its results keep rows of their own.
PRESETS["demo"] = {
    **{k: v for k, v in PRESETS["flag"].items() if k not in ("restarts", "restart_weights")},
    "demo": "search",              # the beam search's path from the level start to the flag (jax_mario.demo.search)
    "demo_pretrain": 2000,         # DQfD pre-trains on the demonstration alone: greedy follows it from the start
    "restarts": "backward",        # start near the path's end, move back as the flag is reached from there
    "backward_stride": 20,         # 15 moves over the 304-step path instead of 30: the budget is 100k steps
    "backward_window": 6,
    "epsilon_start": 0.2,          # a pre-trained agent explores around the path, not at random from scratch
    "epsilon_steps": 30_000,
    "eval_every": 5000,            # 20 evaluations over the 100k-step budget
}


def preset_names() -> tuple[str, ...]:
    return tuple(PRESETS)


def apply_preset(name: str | None, explicit: dict) -> dict:
    """The preset's settings under the ``explicit`` ones (explicit wins); ``explicit`` alone for None.

    Raises ValueError naming the valid presets for an unknown ``name``.
    """
    if name is None:
        return dict(explicit)
    if name not in PRESETS:
        raise ValueError(f"invalid --preset {name!r}: valid presets are {', '.join(PRESETS)}")
    return {**PRESETS[name], **explicit}


def describe(name: str, explicit: dict) -> str:
    """One line: the preset's values, and which of them explicit flags replaced."""
    values = ", ".join(f"{k}={v}" for k, v in PRESETS[name].items())
    replaced = sorted(set(PRESETS[name]) & set(explicit))
    flags = ", ".join("--" + k.replace("_", "-") for k in replaced)
    return f"preset {name}: {values}" + (f"; replaced by explicit flags: {flags}" if replaced else "")
