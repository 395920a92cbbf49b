"""One frozen configuration: the single source of every default (the paper's section 3.7 table).

Every field is a command-line flag of ``bin/train.py`` (``--field-name``), is checked
when the config is built, and is written to the run's ``config.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from dataclasses import dataclass

from jax_mario.envs.actions import ACTION_SETS
from jax_mario.envs.actors import KINDS as ACTOR_KINDS
from jax_mario.envs.mario import REWARDS, STAGES, WORLDS
from jax_mario.starts.frontier import KINDS as RESTARTS, WEIGHTS as RESTART_WEIGHTS
from jax_mario.learner.schedules import SCHEDULES
from jax_mario.variants import VARIANTS

ENVIRONMENTS = ("mario", "corridor")
REPLAYS = ("auto", "stacks", "frames")
LOOPS = ("overlapped", "sequential")
PRIORITIES = ("none", "proportional")
DEMOS = ("none", "search")


def _opt(default, help: str, choices=None, type=None):
    return dataclasses.field(default=default, metadata={"help": help, "choices": choices, "type": type})


@dataclass(frozen=True)
class Config:
    """Training settings; the defaults are the paper's (section 3.7 and its code)."""

    # -- what to learn ------------------------------------------------------------------
    variant: str = _opt("ddqn", "dqn: no target network (Algorithm 1); dqn-target: Nature DQN, what the "
                        "paper's code ran as DDQN; ddqn: double DQN of van Hasselt et al.", VARIANTS)
    env: str = _opt("mario", "environment: Super Mario Bros, or the small pixel corridor that CI learns",
                    ENVIRONMENTS)
    world: int = _opt(1, "world, 1-8", tuple(WORLDS))
    stage: int = _opt(1, "stage, 1-4", tuple(STAGES))
    actions: str = _opt("paper", "action set (paper: Stay Still, Move Right, Jump, Jump Right, High Jump)",
                        tuple(ACTION_SETS))
    reward: str = _opt("paper", "reward: the paper's section 2.3, or the package's own", REWARDS)
    frame_skip: int = _opt(4, "emulator frames per agent step")
    frame_stack: int = _opt(4, "frames stacked into one state")
    stall_steps: int | None = _opt(None, "truncate an episode when x_pos has not grown for this many "
                                   "agent steps (default: never, as the paper)", type=int)
    # -- budget ---------------------------------------------------------------------------
    episodes: int = _opt(10_000, "stop after this many episodes")
    total_steps: int | None = _opt(None, "stop after this many agent steps (default: no limit)", type=int)
    seed: int = _opt(0, "fixes the run on the CPU: initial params, exploration, replay sampling")
    # -- learner (section 3.7 table) -----------------------------------------------------------
    lr: float = _opt(2.5e-4, "Adam learning rate")
    gamma: float = _opt(0.9, "discount rate")
    huber_delta: float = _opt(1.0, "delta of the Huber loss, equation (1)")
    batch_size: int = _opt(32, "transitions per update")
    target_every: int = _opt(5000, "copy the online params to the target params every C updates")
    train_every: int = _opt(1, "agent steps per update (the paper: 1, an update after every step)")
    updates_per_call: int = _opt(1, "K updates per jitted call (lax.scan): every K x train-every agent steps, "
                                 "K batches at once; acting waits K steps for new params (the paper: 1)")
    n_step: int = _opt(1, "n-step returns: sum n rewards, bootstrap with gamma ** n (the paper: 1)")
    learning_starts: int = _opt(32, "learn once the buffer holds this many transitions, and at least "
                                "one batch (the paper: one batch)")
    # -- exploration ---------------------------------------------------------------------------
    epsilon_schedule: str = _opt("paper", "paper: max(end, start * decay ** updates); linear: start to "
                                 "end over --epsilon-steps agent steps", SCHEDULES)
    epsilon_start: float = _opt(1.0, "initial exploration rate")
    epsilon_end: float = _opt(0.02, "final exploration rate")
    epsilon_decay: float = _opt(0.99, "per-update factor of the paper's schedule")
    epsilon_steps: int = _opt(100_000, "agent steps of the linear schedule")
    train_sticky: float = _opt(0.0, "sticky actions in training (Machado et al. 2018, at the agent step): with "
                               "this probability an environment repeats its previous action instead of the chosen "
                               "one, which the replay keeps (jax_mario.envs.sticky); evaluation stays deterministic")
    # -- replay ----------------------------------------------------------------------------------
    buffer_size: int = _opt(30_000, "replay capacity in transitions (30,000 take 1.7 GB as stacks)")
    replay: str = _opt("auto", "stacks: state and next state stored whole (the paper); frames: each frame "
                       "once, 7.5x leaner; auto: frames above 100,000 transitions", REPLAYS)
    # -- levers beyond the paper, all off by default --------------------------------------------
    dueling: bool = _opt(False, "dueling head (Wang et al. 2016): value and advantage streams of 512 units, "
                         "Q = V + A - mean_a A")
    priority: str = _opt("none", "replay sampling: none (uniform, the paper) or proportional to |TD error| ** "
                         "alpha (Schaul et al. 2016)", PRIORITIES)
    priority_alpha: float = _opt(0.6, "prioritized replay: how much the |TD error| shapes sampling (0 = uniform)")
    priority_beta: float = _opt(0.4, "prioritized replay: initial importance-sampling exponent, annealed "
                                "linearly to 1 over --priority-beta-steps")
    priority_beta_steps: int | None = _opt(None, "agent steps over which beta reaches 1 (default: --total-steps, "
                                           "the first of a run continued to more; 1,000,000 without one)", type=int)
    priority_eps: float = _opt(1e-6, "prioritized replay: added to |TD error| so no transition has priority 0")
    restarts: str = _opt("none", "episode starts: none (the level start, the paper), frontier (with "
                         "--restart-prob, from a cell of an archive of states reached before, Go-Explore's "
                         "return-then-explore) or backward (with --restart-prob, from the demonstration's state "
                         "at a step moved back as the agent succeeds from it, Salimans & Chen 2018; needs --demo)",
                         RESTARTS)
    restart_prob: float = _opt(0.5, "frontier and backward restarts: probability that an episode starts from the "
                               "archive or the demonstration")
    restart_cell: int = _opt(32, "frontier restarts: width in x_pos pixels of an archive cell")
    restart_every: int = _opt(8, "frontier restarts: agent steps between save points of an episode")
    restart_weights: str = _opt("count", "frontier restarts: how a cell is drawn: count (Go-Explore: rarely "
                                "chosen and rarely seen cells), difficulty (Florensa et al. 2017: cells whose "
                                "episodes get --restart-reach px further about half the time) or failures "
                                "(Salimans & Chen 2018: cells up to --restart-reach px before where recent "
                                "from-start episodes died or stalled)", RESTART_WEIGHTS)
    restart_reach: int = _opt(256, "difficulty weights: x_pos pixels past its start cell (or the flag) that make "
                              "a restarted episode a success; failure weights: how far before a failure a "
                              "cell is drawn for it")
    # -- a demonstration (Go-Explore's second phase, DQfD): off by default ------------------------
    demo: str = _opt("none", "none, or search: a path from the level start to the flag found by a beam search on "
                     "the run's own environment (jax_mario.demo.search; cached beside the run directory), replayed at "
                     "--demo-share of every batch", DEMOS)
    demo_share: float = _opt(0.25, "with --demo: the share of every batch drawn from the demonstration's store")
    demo_margin: float = _opt(0.8, "with --demo: the large-margin loss's margin l (DQfD: 0.8)")
    demo_margin_weight: float = _opt(1.0, "with --demo: the large-margin loss's weight on demonstration samples "
                                     "(DQfD: 1.0; 0 turns it off)")
    demo_pretrain: int = _opt(0, "with --demo: updates on demonstration samples alone before the first episode "
                              "(DQfD pre-trains)")
    demo_repairs: int = _opt(0, "with --demo search: K repairs, each one wrong action at a step spread along the "
                             "demonstration and the search's way from there to the flag, kept in its store "
                             "(DAgger's expert corrections, jax_mario.demo.repairs; cached beside the demonstration)")
    backward_first: int = _opt(10, "backward restarts: the first start, in agent steps before the demonstration's end")
    backward_stride: int = _opt(10, "backward restarts: agent steps the start moves back by")
    backward_rate: float = _opt(0.5, "backward restarts: the flag rate from the current start that moves it back")
    backward_window: int = _opt(10, "backward restarts: episodes from the current start that rate is taken over")
    backward_spread: float = _opt(0.0, "backward restarts: the share of the demonstration's starts drawn uniformly "
                                  "from the current start to its end (Salimans & Chen's code: 0.2)")
    # -- acting ------------------------------------------------------------------------------------
    num_envs: int = _opt(1, "environments stepped in parallel, each agent step of each one counted (the paper: 1)")
    actors: str = _opt("threads", "how several environments run: threads (nes-py releases the GIL) or one "
                       "subprocess each", ACTOR_KINDS)
    loop: str = _opt("overlapped", "overlapped: act on the params from before the latest update call while it "
                     "runs (acting lags one call); sequential: the paper's order, act, store, update", LOOPS)
    # -- evaluation during training ------------------------------------------------------------
    eval_every: int | None = _opt(None, "every N agent steps, play the online params from the level start: one "
                                  "greedy episode and --eval-episodes at --eval-epsilon, on environments of their "
                                  "own; rows in evaluations.csv, the best params in best.msgpack (default: never)",
                                  type=int)
    eval_episodes: int = _opt(10, "evaluation during training: episodes at --eval-epsilon, besides the greedy one")
    eval_epsilon: float = _opt(0.02, "evaluation during training: exploration (the paper's agents kept 0.02)")
    keep_clears: bool = _opt(False, "evaluation during training: keep the params of every evaluation whose greedy "
                             "episode clears the level as snapshots/clear-STEP.msgpack (its row beside it), the "
                             "members of a snapshot ensemble (bin/export.py --ensemble)")
    # -- the run ---------------------------------------------------------------------------------
    run_dir: str | None = _opt(None, "where to write the run (default runs/<variant>-<world>-<stage>-"
                               "seed<seed>-<timestamp>)", type=str)
    checkpoint_every: int = _opt(25_000, "write the full training state every N agent steps (and at the end)")

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value, choices = getattr(self, f.name), f.metadata["choices"]
            if choices is not None and value not in choices:
                shown = f"{choices[0]}..{choices[-1]}" if isinstance(choices[0], int) else ", ".join(choices)
                raise ValueError(f"invalid --{_flag(f.name)} {value!r}: valid choices are {shown}")
        for name in ("frame_skip", "frame_stack", "episodes", "batch_size", "target_every", "train_every", "n_step",
                     "updates_per_call",
                     "num_envs", "buffer_size", "checkpoint_every", "epsilon_steps", "restart_cell",
                     "restart_every", "restart_reach", "eval_episodes", "backward_first", "backward_stride",
                     "backward_window"):
            _require(name, getattr(self, name) >= 1, "must be >= 1")
        for name in ("stall_steps", "total_steps", "priority_beta_steps", "eval_every"):
            value = getattr(self, name)
            _require(name, value is None or value >= 1, "must be >= 1")
        _require("learning_starts", self.learning_starts >= 0, "must be >= 0")
        _require("lr", self.lr > 0, "must be > 0")
        _require("huber_delta", self.huber_delta > 0, "must be > 0")
        _require("gamma", 0 <= self.gamma <= 1, "must be in [0, 1]")
        _require("epsilon_decay", 0 < self.epsilon_decay <= 1, "must be in (0, 1]")
        _require("train_sticky", 0 <= self.train_sticky < 1, "must be in [0, 1)")
        for name in ("epsilon_start", "epsilon_end", "eval_epsilon"):
            _require(name, 0 <= getattr(self, name) <= 1, "must be in [0, 1]")
        _require("buffer_size", self.buffer_size >= self.batch_size, "must hold at least one batch")
        _require("priority_alpha", self.priority_alpha >= 0, "must be >= 0")
        _require("priority_beta", 0 <= self.priority_beta <= 1, "must be in [0, 1]")
        _require("priority_eps", self.priority_eps > 0, "must be > 0")
        _require("restart_prob", 0 <= self.restart_prob <= 1, "must be in [0, 1]")
        for name in ("dueling", "keep_clears"):
            _require(name, isinstance(getattr(self, name), bool), "must be true or false")
        _require("demo_share", 0 <= self.demo_share < 1, "must be in [0, 1)")
        _require("demo_margin", self.demo_margin >= 0, "must be >= 0")
        _require("demo_margin_weight", self.demo_margin_weight >= 0, "must be >= 0")
        _require("demo_pretrain", self.demo_pretrain >= 0, "must be >= 0")
        _require("demo_repairs", self.demo_repairs >= 0, "must be >= 0")
        _require("demo_repairs", self.demo_repairs == 0 or self.demo == "search",
                 "repairs are searched: give --demo search too")
        _require("backward_rate", 0 < self.backward_rate <= 1, "must be in (0, 1]")
        _require("backward_spread", 0 <= self.backward_spread <= 1, "must be in [0, 1]")
        _require("restarts", self.restarts != "backward" or self.demo != "none",
                 "backward starts from a demonstration: give --demo search too")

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
