"""Experiments over many runs: grids of trials on Ray (bin/sweep.py) and their statistics (bin/compare.py)."""
