"""The one way every figure of the analysis part gets pyplot: headless (Agg), imported on first use
so that reading logs never loads matplotlib."""

from __future__ import annotations


def pyplot():
    """matplotlib.pyplot on the Agg backend: figures are written to files, no display is needed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
