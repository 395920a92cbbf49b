"""Reading finished runs: the figures, the diagnostics and the statistics of their logs (no JAX, no training)."""
