"""The backward curriculum over a demonstration (``--restarts backward``).

Salimans & Chen (2018, "Learning Montezuma's Revenge from a Single Demonstration") start
episodes from a state of one demonstration near its end and move the start back once the
agent, from there, does as well as the demonstration often enough; the rest is ordinary RL.
Go-Explore's second phase (Ecoffet et al. 2021) robustifies its found paths so. Here the
demonstration is a list of agent actions from the level start to the flag (jax_mario.demo.search),
and a start is a prefix of it: the emulator is deterministic, so replaying the prefix returns
to the state exactly, and the actors cache each prefix's native save state, as the frontier
restarts' archive does (jax_mario.starts.frontier).

The rule, with tau the start (agent steps into the demonstration):

- tau begins ``first`` steps before the demonstration's end;
- an episode starts from tau with probability ``prob``, else from the level start (those are
  the episodes that count: a start from the demonstration is never a win);
- once the last ``window`` episodes started from the current tau reached the flag at a rate of
  at least ``rate``, tau moves back by ``stride`` steps (not below 0) and the count begins anew;
  episodes started from an earlier tau do not count for the new one;
- at tau 0 every episode starts at the level start;
- with ``spread`` > 0, that share of the starts from the demonstration are drawn uniformly from
  [tau, end) instead (Salimans & Chen's released code draws 20 % so, ``frac_sample``): the path
  already learned stays in practice from every point of it, each time with the exploration's
  own perturbations, where the starts at tau alone only revisit it by following it. These
  starts never count for tau's move;
- with ``noise`` K > 0, a start from the demonstration is perturbed: k ~ U{0..K} uniformly random
  actions are taken from its state before the episode begins (none kept if they end it), so that
  the agent practises recovering from states just off the path, as its own mistakes and sticky
  actions put it there (the perturbation probe's wrong action, at the start). They count for tau:
  the start moves back once the agent reaches the flag from tau's perturbed states often enough.

Host-side: no JAX. Its position, counts and draws are JSON in every checkpoint.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from jax_mario.starts.level_start import LevelStart


def moved_back(tau: int, outcomes: list, window: int, rate: float, stride: int) -> int:
    """The start after ``outcomes`` (flags of the episodes started from ``tau``, oldest first):
    ``stride`` earlier once the last ``window`` of them reach ``rate``, else ``tau``."""
    if len(outcomes) >= window and np.mean(outcomes[-window:]) >= rate:
        return max(0, tau - stride)
    return tau


@dataclass
class Start:
    """Where environment i's episode under way began: a tau, or None for the level start."""

    tau: int | None = None
    noise: list = field(default_factory=list)  # the perturbation's actions taken after the state at tau


class BackwardRestarts(LevelStart):
    """The curriculum's position, the outcomes at it and each environment's start (see the module doc)."""

    def __init__(self, demo_actions: list, num_envs: int, prob: float, seed: int, first: int = 10,
                 stride: int = 10, rate: float = 0.5, window: int = 10, spread: float = 0.0, noise: int = 0,
                 num_actions: int = 5):
        if not demo_actions:
            raise ValueError("the backward curriculum needs a demonstration with at least one action")
        if not 0 <= prob <= 1 or not 0 < rate <= 1 or not 0 <= spread <= 1 or min(first, stride, window) < 1:
            raise ValueError(f"invalid backward curriculum: prob {prob}, rate {rate} and spread {spread} in [0, 1] "
                             f"(rate > 0), first {first}, stride {stride} and window {window} >= 1")
        self.demo = [int(a) for a in demo_actions]
        self.prob, self.stride, self.rate, self.window, self.spread = prob, stride, rate, window, spread
        self.noise, self.num_actions = int(noise), int(num_actions)
        self.tau = max(0, len(self.demo) - first)
        self.outcomes: list[int] = []  # flags of the ended episodes started from the current tau
        self.moves: list[int] = []  # every tau the start moved to, in order
        self.starts = [Start() for _ in range(num_envs)]
        # Its own generator, from the run's seed: the starts do not disturb any other draw.
        self.rng = np.random.default_rng([seed, 0xBAC])

    def after_step(self, actors, i: int, actions: list, x_pos: int, ended: bool, flag: bool = False) -> None:
        s = self.starts[i]
        if not ended or s.tau is None or s.tau != self.tau:
            return
        self.outcomes.append(int(bool(flag)))
        tau = moved_back(self.tau, self.outcomes, self.window, self.rate, self.stride)
        if tau != self.tau:
            self.tau, self.outcomes = tau, []
            self.moves.append(tau)

    def start(self, actors, i: int):
        s = self.starts[i]
        from_demo = self.rng.random() < self.prob  # drawn at every episode end, so the stream of draws is fixed
        if not from_demo or self.tau == 0:
            s.tau, s.noise = None, []
            return None
        s.tau = self.tau
        # The further draws only with a spread or noise, so that runs without keep their stream of draws.
        if self.spread and self.rng.random() < self.spread:
            s.tau = int(self.rng.integers(self.tau, len(self.demo)))
        noise = []
        if self.noise:
            k = int(self.rng.integers(0, self.noise + 1))
            noise = [int(a) for a in self.rng.integers(0, self.num_actions, k)]
        obs, info = actors.restore(i, ("demo", s.tau), self.demo[:s.tau], noise)
        s.noise = noise[:info.get("after", 0)]
        return obs, info

    def path(self, i: int) -> list:
        tau = self.starts[i].tau
        return [] if tau is None else self.demo[:tau] + self.starts[i].noise

    def state(self) -> dict:
        return {"tau": self.tau, "outcomes": list(self.outcomes), "moves": list(self.moves),
                "starts": [asdict(s) for s in self.starts], "rng": self.rng.bit_generator.state,
                "demo_length": len(self.demo)}

    def load_state(self, state: dict) -> None:
        if len(state["starts"]) != len(self.starts):
            raise ValueError(f"holds {len(state['starts'])} environments' starts, the config {len(self.starts)}")
        if state["demo_length"] != len(self.demo):
            raise ValueError(f"its demonstration has {state['demo_length']} actions, this one {len(self.demo)}")
        self.tau, self.outcomes, self.moves = int(state["tau"]), list(state["outcomes"]), list(state["moves"])
        self.starts = [Start(**s) for s in state["starts"]]
        self.rng.bit_generator.state = state["rng"]
