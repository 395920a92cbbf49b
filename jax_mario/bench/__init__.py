"""The benchmarks (bin/bench.py): every figure against a reference measured in the same run."""
