#!/usr/bin/env python
"""IQM, bootstrap confidence intervals and probability of improvement over runs:
`python bin/compare.py DIR... [--group-by FIELD] [--metric M] [--every STEPS] [--passed X,...]` (see --help)."""

import sys

from jax_mario.cli.compare import main

if __name__ == "__main__":
    sys.exit(main())
