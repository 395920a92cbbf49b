"""The level start, where every episode of the paper begins, and the interface of every other start.

The loop asks a starting-state scheme three things: after each agent step (``after_step``), where
environment i's next episode starts (``start``: None for the level start, which the actors reset
to), and the actions from the level start to the episode under way (``path``, what a resume
replays); and its ``state`` for the checkpoint.
"""

from __future__ import annotations


class LevelStart:
    """Every episode starts at the level start (the paper): the interface every starting-state scheme
    keeps (frontier restarts, the backward curriculum), doing nothing."""

    def after_step(self, actors, i: int, actions: list, x_pos: int, ended: bool, flag: bool = False) -> None:
        pass

    def start(self, actors, i: int):
        """``(obs, info)`` of the archived state the next episode of environment i starts from,
        or None for the level start (the actors reset it already)."""
        return None

    def path(self, i: int) -> list:
        """Actions from the level start to the start of environment i's episode under way."""
        return []

    def state(self) -> dict:
        return {}

    def load_state(self, state: dict) -> None:
        pass
