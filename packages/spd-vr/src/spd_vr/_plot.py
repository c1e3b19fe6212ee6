"""matplotlib behind spd-vr's `plot` extra (the evaluation stage plot, the episode debugger's joint plot)."""

from __future__ import annotations


def pyplot():
    """matplotlib.pyplot on the Agg backend (files and images, no window); ImportError names the extra."""
    try:
        import matplotlib
    except ImportError as e:
        raise ImportError(
            "spd-vr's plots need matplotlib: install spd-vr[plot] (or `pip install matplotlib`)"
        ) from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
