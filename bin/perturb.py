#!/usr/bin/env python
"""One wrong action at each step of the greedy episode: `python bin/perturb.py models/ddqn-1-1.msgpack`."""

import sys

from jax_mario.cli.perturb import perturb_main

if __name__ == "__main__":
    sys.exit(perturb_main())
