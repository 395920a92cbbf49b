"""jax-mario: DQN and Double DQN for Super Mario Bros in JAX/Flax (Grebenisan et al. 2019)."""

from jax_mario.env import ACTION_SETS, MarioEnv, make_env

__all__ = ["ACTION_SETS", "MarioEnv", "make_env"]
__version__ = "0.1.0"
