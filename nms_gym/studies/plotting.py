"""Off-screen matplotlib figures for every module that draws (matplotlib is the optional ``plot`` extra)."""

from __future__ import annotations

from typing import Any


def new_figure(nrows: int = 1, ncols: int = 1, **kwargs: Any) -> tuple[Any, Any]:
    """A matplotlib figure and its axes, drawn off-screen without touching the global (pyplot) backend.

    Raises:
        ImportError: matplotlib is not installed (the message names the extra to install).
    """
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover
        raise ImportError("figures need matplotlib: pip install 'nms_gym[plot]'") from exc
    figsize = kwargs.pop("figsize", None)
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)
