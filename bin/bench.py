#!/usr/bin/env python
"""Benchmarks with ratios against a same-run reference: `python bin/bench.py env [--json]`."""

import sys

from jax_mario.cli.bench import main

if __name__ == "__main__":
    sys.exit(main())
