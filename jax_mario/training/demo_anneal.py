"""Annealing the demonstration once the agent has cleared the level (``--demo-anneal N``).

DQfD keeps its demonstration and margin loss for good (Hester et al. 2018); Go-Explore's robustified
policies were trained past their demonstrations by RL alone (Ecoffet et al. 2021). With a fixed
share, a quarter of every batch and the large-margin loss hold the greedy policy to the
demonstration's timing, and off its path only the TD target speaks. Here, from the first
evaluation whose greedy episode clears the level (agent step c), both fall linearly to zero over
N agent steps:

    f(t) = 1 for t < c, max(0, 1 - (t - c) / N) after;   share(t) = f(t) demo_share,
    margin weight on each demonstration sample = f(t) demo_margin_weight.

f is a function of the step and of c, which the evaluations' state keeps in every checkpoint, so a
resumed run anneals as one that never stopped. Host-side: no JAX.
"""

from __future__ import annotations


def anneal_factor(steps: int, first_clear: int | None, span: int) -> float:
    """f(t) above: 1 before the first greedy clear (None: not yet), then linear to 0 over ``span`` steps."""
    if first_clear is None or steps < first_clear:
        return 1.0
    return max(0.0, 1.0 - (steps - first_clear) / span)


class FixedDemonstration:
    """The demonstration's share and margin weight as the config says, for good (DQfD; the default)."""

    def apply(self, replay, steps: int, first_clear: int | None) -> None:
        pass


class AnnealedDemonstration:
    """Sets the demonstration replay's share and per-sample margin weight to f(t) of the config's."""

    def __init__(self, share: float, span: int):
        self.share, self.span = share, span

    def apply(self, replay, steps: int, first_clear: int | None) -> None:
        f = anneal_factor(steps, first_clear, self.span)
        replay.share, replay.margin_scale = self.share * f, f
