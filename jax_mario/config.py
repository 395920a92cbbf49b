"""One frozen configuration: the single source of every default (the paper's section 3.7 table).

Every field is a command-line flag of ``bin/train.py`` (``--field-name``) with a one-line help
(the long story of each lever: docs/training.md and docs/levers.md), carries its valid choices or
bounds beside it, is checked when the config is built, and is written to the run's ``config.json``.

The config owns the tuples of valid choices; the parts they name import them from here. It
imports nothing of the game, the loop or JAX, so reading a config.json (run directories,
analysis, compare.py) loads no emulator (tests/test_config.py, in a fresh interpreter).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from dataclasses import dataclass

# -- the valid choices ------------------------------------------------------------------------
VARIANTS = ("dqn", "dqn-target", "ddqn")  # the learner's own list must match (tests/test_config.py)
ENVIRONMENTS = ("mario", "corridor")
WORLDS = tuple(range(1, 9))
STAGES = tuple(range(1, 5))
ACTIONS = ("paper", "right_only", "simple", "complex")  # jax_mario.envs.actions.ACTION_SETS' keys
REWARDS = ("paper", "package")
SCHEDULES = ("paper", "linear")  # jax_mario.learner.schedules' own list must match
REPLAYS = ("auto", "stacks", "frames")
PRIORITIES = ("none", "proportional")
RESTARTS = ("none", "frontier", "backward")
RESTART_WEIGHTS = ("count", "difficulty", "failures")
DEMOS = ("none", "search")
ACTORS = ("threads", "processes")
LOOPS = ("overlapped", "sequential")
NETWORKS = ("nature", "small")  # jax_mario.learner.networks.FEATURES' keys
STICKY_AT = ("step", "frame")  # jax_mario.envs.sticky.executed: a whole agent step, or Machado et al.'s frame


@dataclass(frozen=True)
class Bounds:
    """A numeric field's valid interval: ``low`` and ``high`` (None: unbounded), each closed or open."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def holds(self, value) -> bool:
        return ((self.low is None or (value > self.low if self.low_open else value >= self.low))
                and (self.high is None or (value < self.high if self.high_open else value <= self.high)))

    def __str__(self) -> str:
        if self.high is None:
            return f"must be {'>' if self.low_open else '>='} {self.low}"
        return f"must be in {'(' if self.low_open else '['}{self.low}, {self.high}{')' if self.high_open else ']'}"


POSITIVE_INT = Bounds(1)  # counts and sizes
NON_NEGATIVE = Bounds(0)
POSITIVE = Bounds(0, low_open=True)
UNIT = Bounds(0, 1)  # probabilities and rates


def _opt(default, help: str, choices=None, type=None, bounds: Bounds | None = None):
    return dataclasses.field(default=default, metadata={"help": help, "choices": choices, "type": type,
                                                        "bounds": bounds})


@dataclass(frozen=True)
class Config:
    """Training settings; the defaults are the paper's (section 3.7 and its code)."""

    # -- what to learn ------------------------------------------------------------------
    variant: str = _opt("ddqn", "dqn: no target network (Algorithm 1); dqn-target: Nature DQN; ddqn: double DQN",
                        VARIANTS)
    env: str = _opt("mario", "environment: Super Mario Bros, or the pixel corridor CI learns", ENVIRONMENTS)
    world: int = _opt(1, "world, 1-8", WORLDS)
    stage: int = _opt(1, "stage, 1-4", STAGES)
    actions: str = _opt("paper", "action set (paper: Stay Still, Move Right, Jump, Jump Right, High Jump)", ACTIONS)
    reward: str = _opt("paper", "reward: the paper's section 2.3, or the package's own", REWARDS)
    frame_skip: int = _opt(4, "emulator frames per agent step", bounds=POSITIVE_INT)
    frame_stack: int = _opt(4, "frames stacked into one state", bounds=POSITIVE_INT)
    stall_steps: int | None = _opt(None, "end an episode after this many agent steps without a new max x_pos "
                                   "(default: never, as the paper)", type=int, bounds=POSITIVE_INT)
    # -- budget ---------------------------------------------------------------------------
    episodes: int = _opt(10_000, "stop after this many episodes", bounds=POSITIVE_INT)
    total_steps: int | None = _opt(None, "stop after this many agent steps (default: no limit)", type=int,
                                   bounds=POSITIVE_INT)
    seed: int = _opt(0, "fixes the run on the CPU: initial params, exploration, replay sampling")
    # -- learner (section 3.7 table) -----------------------------------------------------------
    lr: float = _opt(2.5e-4, "Adam learning rate", bounds=POSITIVE)
    gamma: float = _opt(0.9, "discount rate", bounds=UNIT)
    huber_delta: float = _opt(1.0, "delta of the Huber loss, equation (1)", bounds=POSITIVE)
    batch_size: int = _opt(32, "transitions per update", bounds=POSITIVE_INT)
    target_every: int = _opt(5000, "copy the online params to the target params every C updates",
                             bounds=POSITIVE_INT)
    train_every: int = _opt(1, "agent steps per update (the paper: 1)", bounds=POSITIVE_INT)
    updates_per_call: int = _opt(1, "K updates per jitted call (lax.scan), K batches every K x --train-every steps",
                                 bounds=POSITIVE_INT)
    n_step: int = _opt(1, "n-step returns: sum n rewards, bootstrap with gamma ** n (the paper: 1)",
                       bounds=POSITIVE_INT)
    learning_starts: int = _opt(32, "learn once the buffer holds this many transitions and one batch",
                                bounds=NON_NEGATIVE)
    # -- exploration ---------------------------------------------------------------------------
    epsilon_schedule: str = _opt("paper", "paper: max(end, start * decay ** updates); linear: over --epsilon-steps",
                                 SCHEDULES)
    epsilon_start: float = _opt(1.0, "initial exploration rate", bounds=UNIT)
    epsilon_end: float = _opt(0.02, "final exploration rate", bounds=UNIT)
    epsilon_decay: float = _opt(0.99, "per-update factor of the paper's schedule", bounds=Bounds(0, 1, low_open=True))
    epsilon_steps: int = _opt(100_000, "agent steps of the linear schedule", bounds=POSITIVE_INT)
    train_sticky: float = _opt(0.0, "sticky actions in training (Machado et al. 2018): repeat the last action with "
                               "this probability", bounds=Bounds(0, 1, high_open=True))
    train_sticky_at: str = _opt("step", "what --train-sticky repeats: a whole agent step, or each frame (Machado's, "
                                "as evaluations)", STICKY_AT)
    # -- replay ----------------------------------------------------------------------------------
    buffer_size: int = _opt(30_000, "replay capacity in transitions", bounds=POSITIVE_INT)
    replay: str = _opt("auto", "stacks (the paper's), frames (each frame once), auto: frames above 100,000",
                       REPLAYS)
    # -- levers beyond the paper, all off by default --------------------------------------------
    dueling: bool = _opt(False, "dueling head (Wang et al. 2016): Q = V + A - mean_a A")
    network: str = _opt("nature", "Q-network size: nature (the paper's CNN) or small (a few filters, for tests)",
                        NETWORKS)
    augment_shift: int = _opt(0, "DrQ's random shift of every batch: pad by this many pixels, crop back (0 off; "
                              "DrQ: 4)", bounds=NON_NEGATIVE)
    target_epsilon: float = _opt(0.0, "bootstrap on the epsilon-greedy policy's value at this epsilon (Expected Sarsa; "
                                 "0: the max)", bounds=Bounds(0, 1, high_open=True))
    average_updates: int = _opt(0, "evaluate and export a moving average of the online params over about H "
                                "updates (0: off)", bounds=NON_NEGATIVE)
    priority: str = _opt("none", "replay sampling: none (uniform) or proportional (Schaul et al. 2016)", PRIORITIES)
    priority_alpha: float = _opt(0.6, "prioritized replay: how much |TD error| shapes sampling (0: uniform)",
                                 bounds=NON_NEGATIVE)
    priority_beta: float = _opt(0.4, "prioritized replay: initial importance-sampling exponent, annealed to 1",
                                bounds=UNIT)
    priority_beta_steps: int | None = _opt(None, "agent steps over which beta reaches 1 (default: --total-steps, "
                                           "else 1,000,000)", type=int, bounds=POSITIVE_INT)
    priority_eps: float = _opt(1e-6, "prioritized replay: added to |TD error|, so no priority is 0", bounds=POSITIVE)
    restarts: str = _opt("none", "episode starts: none (the level start), frontier (an archive) or backward "
                         "(a demonstration's states)", RESTARTS)
    restart_prob: float = _opt(0.5, "frontier and backward: probability that an episode starts off the level start",
                               bounds=UNIT)
    restart_cell: int = _opt(32, "frontier: width in x_pos pixels of an archive cell", bounds=POSITIVE_INT)
    restart_every: int = _opt(8, "frontier: agent steps between save points of an episode", bounds=POSITIVE_INT)
    restart_weights: str = _opt("count", "frontier: how a cell is drawn: count, difficulty or failures",
                                RESTART_WEIGHTS)
    restart_reach: int = _opt(256, "frontier: x_pos pixels a difficulty success needs, a failure weighs back over",
                              bounds=POSITIVE_INT)
    restart_refresh: float = _opt(0.0, "frontier: chance that a save point in an archived cell replaces its state "
                                  "(0: keep the first)", bounds=UNIT)
    # -- a demonstration (Go-Explore's second phase, DQfD): off by default ------------------------
    demo: str = _opt("none", "none, or search: a beam search's path to the flag, replayed in every batch", DEMOS)
    demo_share: float = _opt(0.25, "with --demo: the share of every batch drawn from the demonstration",
                             bounds=Bounds(0, 1, high_open=True))
    demo_margin: float = _opt(0.8, "with --demo: the large-margin loss's margin l (DQfD: 0.8)", bounds=NON_NEGATIVE)
    demo_margin_weight: float = _opt(1.0, "with --demo: the large-margin loss's weight (0 turns it off)",
                                     bounds=NON_NEGATIVE)
    demo_pretrain: int = _opt(0, "with --demo: updates on the demonstration alone before the first episode",
                              bounds=NON_NEGATIVE)
    demo_repairs: int = _opt(0, "with --demo search: K searches from one wrong action off the path to the flag",
                             bounds=NON_NEGATIVE)
    demo_anneal: int = _opt(0, "with --demo: after the first greedy clear, share and margin fall to 0 over N agent "
                            "steps (0 off)", bounds=NON_NEGATIVE)
    backward_first: int = _opt(10, "backward: the first start, in agent steps before the demonstration's end",
                               bounds=POSITIVE_INT)
    backward_stride: int = _opt(10, "backward: agent steps the start moves back by", bounds=POSITIVE_INT)
    backward_rate: float = _opt(0.5, "backward: the flag rate from the current start that moves it back",
                                bounds=Bounds(0, 1, low_open=True))
    backward_window: int = _opt(10, "backward: episodes from the current start that rate is taken over",
                                bounds=POSITIVE_INT)
    backward_spread: float = _opt(0.0, "backward: share of starts drawn uniformly from the current start to the end",
                                  bounds=UNIT)
    backward_noise: int = _opt(0, "backward: up to K random actions after a demonstration start (0 off)",
                               bounds=NON_NEGATIVE)
    # -- acting ------------------------------------------------------------------------------------
    num_envs: int = _opt(1, "environments stepped in parallel, every agent step counted (the paper: 1)",
                         bounds=POSITIVE_INT)
    actors: str = _opt("threads", "how several environments run: threads, or one subprocess each", ACTORS)
    loop: str = _opt("overlapped", "overlapped: act while the update runs (one call behind); sequential: the paper's",
                     LOOPS)
    # -- evaluation during training ------------------------------------------------------------
    eval_every: int | None = _opt(None, "every N agent steps, a greedy and --eval-episodes episodes from the level "
                                  "start (default: never)", type=int, bounds=POSITIVE_INT)
    eval_episodes: int = _opt(10, "evaluation during training: episodes at --eval-epsilon", bounds=POSITIVE_INT)
    eval_epsilon: float = _opt(0.02, "evaluation during training: exploration (the paper's: 0.02)", bounds=UNIT)
    eval_sticky: float = _opt(0.0, "evaluation during training: its --eval-epsilon episodes under sticky actions "
                              "(each frame)", bounds=Bounds(0, 1, high_open=True))
    keep_clears: bool = _opt(False, "evaluation during training: keep the params of every greedy clear")
    keep_evals: bool = _opt(False, "evaluation during training: keep the params of every evaluation (the members "
                            "of a snapshot ensemble)")
    # -- the run ---------------------------------------------------------------------------------
    run_dir: str | None = _opt(None, "where to write the run (default runs/<variant>-<world>-<stage>-seed<seed>-"
                               "<timestamp>)", type=str)
    init_params: str | None = _opt(None, "a fine-tune: start the online and target params from this .msgpack, not "
                                   "the seed's draw", type=str)
    checkpoint_every: int = _opt(25_000, "write the full training state every N agent steps (and at the end)",
                                 bounds=POSITIVE_INT)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value, choices, bounds = getattr(self, f.name), f.metadata["choices"], f.metadata["bounds"]
            if choices is not None and value not in choices:
                shown = f"{choices[0]}..{choices[-1]}" if isinstance(choices[0], int) else ", ".join(choices)
                raise ValueError(f"invalid --{_flag(f.name)} {value!r}: valid choices are {shown}")
            if isinstance(f.default, bool):
                _require(f.name, isinstance(value, bool), "must be true or false")
            if bounds is not None and value is not None:
                _require(f.name, bounds.holds(value), str(bounds))
        # The settings that depend on one another.
        _require("buffer_size", self.buffer_size >= self.batch_size, "must hold at least one batch")
        _require("demo_repairs", self.demo_repairs == 0 or self.demo == "search",
                 "repairs are searched: give --demo search too")
        _require("restarts", self.restarts != "backward" or self.demo != "none",
                 "backward starts from a demonstration: give --demo search too")
        _require("train_sticky_at", self.train_sticky_at == "step" or self.env == "mario",
                 "the corridor has no frames: give --train-sticky-at step")
        _require("eval_sticky", self.eval_sticky == 0 or self.env == "mario",
                 "the corridor has no sticky actions: drop --eval-sticky")
        _require("demo_anneal", self.demo_anneal == 0 or (self.demo != "none" and self.eval_every is not None),
                 "anneals from the first greedy clear of an evaluation: give --demo and --eval-every too")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "Config":
        """A config from a dict such as config.json's ``config``; unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - names
        if unknown:
            raise ValueError(f"unknown config keys {sorted(unknown)}: valid keys are {sorted(names)}")
        return cls(**values)

    def replace(self, **changes) -> "Config":
        return dataclasses.replace(self, **changes)

    @property
    def beta_steps(self) -> int:
        """Agent steps over which prioritized replay's beta reaches 1: --priority-beta-steps, else
        --total-steps, else 1,000,000."""
        return self.priority_beta_steps or self.total_steps or 1_000_000

    def continued(self, **changes) -> "Config":
        """This run's config, to go on from its checkpoint with ``changes`` (a larger --total-steps).

        A new budget does not move a schedule the run is following: prioritized replay's beta
        keeps annealing over the horizon the run began with (priority_beta_steps, when left to
        its default, is pinned to it), as epsilon keeps its epsilon_steps."""
        moved = changes.get("total_steps", self.total_steps) != self.total_steps
        if self.priority != "none" and self.priority_beta_steps is None and moved:
            changes = {"priority_beta_steps": self.beta_steps, **changes}
        return self.replace(**changes)

    def __str__(self) -> str:
        return json.dumps(self.to_dict(), indent=2)


def config_differences(a: Config, b: Config, ignore=()) -> list[str]:
    """The settings in which two configs differ, but those in ``ignore``: whether a run directory holds
    the run a command asks for (bench.py learn, a sweep's trial) or another."""
    x, y = a.to_dict(), b.to_dict()
    return [k for k in x if k not in ignore and x[k] != y[k]]


def _flag(name: str) -> str:
    return name.replace("_", "-")


def _require(name: str, ok: bool, why: str) -> None:
    if not ok:
        raise ValueError(f"invalid --{_flag(name)}: {why}")


def add_config_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per Config field; a flag not given is absent from the parsed namespace."""
    for f in dataclasses.fields(Config):
        if isinstance(f.default, bool):  # --dueling / --no-dueling
            parser.add_argument(f"--{_flag(f.name)}", dest=f.name, action=argparse.BooleanOptionalAction,
                                default=argparse.SUPPRESS, help=f"{f.metadata['help']} (default: {f.default})")
            continue
        kind = f.metadata["type"] or type(f.default)
        parser.add_argument(
            f"--{_flag(f.name)}", dest=f.name, type=kind, choices=f.metadata["choices"],
            default=argparse.SUPPRESS, metavar=None if f.metadata["choices"] else f.name.upper(),
            help=f"{f.metadata['help']} (default: {f.default})",
        )
