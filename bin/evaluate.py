#!/usr/bin/env python
"""Play saved params or the random policy: `python bin/evaluate.py RUN_DIR --episodes 10 --record agent.gif`."""

import sys

from jax_mario.cli.evaluate import evaluate_main

if __name__ == "__main__":
    sys.exit(evaluate_main())
