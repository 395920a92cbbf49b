"""The action sets (paper section 2.4): which NES buttons each of an agent's actions holds down.

An action set is a tuple of button combinations, one an action; the environment presses an
action's buttons as one controller byte on every frame of a step. A module of its own, apart from
the environment's frame loop (jax_mario.envs.mario, which still answers both names), because the config,
the demonstration's macros and the benchmarks' stock wrapper stack read the sets, not the loop.
"""

from __future__ import annotations

import numpy as np
from gym_super_mario_bros.actions import COMPLEX_MOVEMENT, RIGHT_ONLY, SIMPLE_MOVEMENT
from nes_py.wrappers import JoypadSpace

# Section 2.4: Stay Still, Move Right, Jump, Jump Right, High Jump.
PAPER_ACTIONS = (("NOOP",), ("right",), ("A",), ("right", "A"), ("right", "A", "B"))

ACTION_SETS = {
    "paper": PAPER_ACTIONS,
    "right_only": tuple(map(tuple, RIGHT_ONLY)),
    "simple": tuple(map(tuple, SIMPLE_MOVEMENT)),
    "complex": tuple(map(tuple, COMPLEX_MOVEMENT)),
}


def action_bytes(action_set: str) -> tuple[int, ...]:
    """Controller bytes (NES button bitmaps) of a named action set, in action order."""
    if action_set not in ACTION_SETS:
        raise ValueError(
            f"unknown action set {action_set!r}: valid choices are {', '.join(map(repr, ACTION_SETS))}"
        )
    button_map = JoypadSpace._button_map
    return tuple(
        int(np.bitwise_or.reduce([button_map[b] for b in buttons]))
        for buttons in ACTION_SETS[action_set]
    )
