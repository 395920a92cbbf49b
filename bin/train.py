#!/usr/bin/env python
"""Train on Super Mario Bros: `python bin/train.py --variant ddqn` (see --help)."""

import sys

from jax_mario.cli.train import train_main

if __name__ == "__main__":
    sys.exit(train_main())
