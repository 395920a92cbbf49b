"""The pure JAX learner: the Nature CNN, the targets and losses, the jitted Adam update, epsilon-greedy
acting and its schedules. Imports nothing of the game, the loop or the config (tests/test_layers.py).

The public face, as rlax keeps one: ``from jax_mario.learner import create_state, update, make_policy``.
Each name is imported on first use (PEP 562), so that the host-side loop's ``learner.schedules``
(plain Python) loads no JAX.
"""

import importlib

_HOME = {  # public name -> the module that defines it
    "QNetwork": "networks", "init_params": "networks", "q_network": "networks",
    "make_policy": "policy", "make_stepped_policy": "policy",
    "epsilon_at": "schedules", "linear_epsilon": "schedules", "make_schedule": "schedules",
    "paper_epsilon": "schedules",
    "LearnerState": "updates", "bootstrap_target": "updates", "create_state": "updates", "huber": "updates",
    "large_margin_loss": "updates", "pretrain": "updates", "update": "updates", "update_many": "updates",
}
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name in _HOME:
        return getattr(importlib.import_module(f"jax_mario.learner.{_HOME[name]}"), name)
    raise AttributeError(f"module 'jax_mario.learner' has no attribute {name!r}")


def __dir__():
    return __all__
