#!/usr/bin/env python
"""The paper's Figure 1: `python bin/plot.py RUN_DIR [RUN_DIR ...] -o figure1.png`."""

import sys

from jax_mario.cli.plot import plot_main

if __name__ == "__main__":
    sys.exit(plot_main())
