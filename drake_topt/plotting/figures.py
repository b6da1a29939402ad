"""The figure helpers every plot module uses: a new figure on the non-interactive backend, and
saving it as a PNG."""

from __future__ import annotations

from pathlib import Path

__all__ = ["new_figure", "save_figure"]


def new_figure(rows: int = 1, cols: int = 1, **kw):
    """``(figure, axes)`` from ``matplotlib.pyplot.subplots(rows, cols, squeeze=False, **kw)``.

    matplotlib is imported here, with the Agg backend unless one was already chosen (an
    interactive session keeps its backend).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def save_figure(fig, path, *, dpi: int = 110) -> Path:
    """Lay out, save as PNG at ``path`` and close ``fig``; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)
