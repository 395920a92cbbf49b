#!/usr/bin/env python
"""Train a grid of runs on Ray: `python bin/sweep.py EXP_DIR --variants dqn ddqn --seeds 0-4` (see --help)."""

import sys

from jax_mario.cli.sweep import main

if __name__ == "__main__":
    sys.exit(main())
