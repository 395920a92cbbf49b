#!/usr/bin/env python
"""A run's params as a shipped agent: `python bin/export.py RUN_DIR --params best --out models/ddqn-1-1.msgpack`."""

import sys

from jax_mario.cli.export import export_main

if __name__ == "__main__":
    sys.exit(export_main())
