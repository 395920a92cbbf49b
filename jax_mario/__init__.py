"""jax-mario: DQN and Double DQN for Super Mario Bros in JAX/Flax (Grebenisan et al. 2019)."""

__all__ = ["ACTION_SETS", "MarioEnv", "make_env"]
__version__ = "0.1.0"


def __getattr__(name: str):
    """``from jax_mario import make_env`` (and ``MarioEnv``, ``ACTION_SETS``) imports the environment on
    first use (PEP 562), so that ``import jax_mario.learner``, the pure math, loads no emulator."""
    if name in __all__:
        from jax_mario import env

        return getattr(env, name)
    raise AttributeError(f"module 'jax_mario' has no attribute {name!r}")
