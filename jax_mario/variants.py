"""The learner's variants by name: dqn, dqn-target, ddqn (what each computes: jax_mario.learner.updates).

Apart from the learner, which is JAX, so that a config checks ``--variant`` and a sweep lists the
variants without loading JAX, and the learner imports nothing of the config, the game or the loop.
"""

VARIANTS = ("dqn", "dqn-target", "ddqn")
