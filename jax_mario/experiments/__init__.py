"""Experiments over many runs: grids of trials on Ray (bin/sweep.py) and statistics across runs (bin/compare.py)."""
