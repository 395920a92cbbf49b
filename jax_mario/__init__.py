"""jax-mario: DQN and Double DQN for Super Mario Bros in JAX/Flax (Grebenisan et al. 2019).

The package by part (docs/layout.md): ``envs`` the game, ``learner`` the pure JAX learner,
``replay`` the replay memories, ``starts`` the episodes' starting states, ``demo`` the
demonstration, ``training`` the run, ``storage`` its files, ``playback`` playing params back,
``cli`` the command lines; ``analysis``, ``bench`` and ``experiments`` stand on them.
``config`` holds every default, ``presets`` named sets of them.
"""

__all__ = ["ACTION_SETS", "MarioEnv", "make_env"]
__version__ = "0.1.0"


def __getattr__(name: str):
    """``from jax_mario import make_env`` (and ``MarioEnv``, ``ACTION_SETS``) imports the environment on
    first use (PEP 562), so that ``import jax_mario.learner``, the pure math, loads no emulator."""
    if name in __all__:
        from jax_mario.envs import mario

        return getattr(mario, name)
    raise AttributeError(f"module 'jax_mario' has no attribute {name!r}")
