"""The one matplotlib setup of the project's figures: drawn off-screen by Agg, saved at one resolution.

A figure is made here as a :class:`matplotlib.figure.Figure` on an Agg canvas, outside pyplot
(matplotlib's advice for figures written to files): nothing selects a backend for the whole
process, so a display is never needed and a notebook that calls the benchmark keeps its own
backend, and no pyplot state holds the figure, so there is nothing to close.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: The resolution of every saved figure [dots per inch].
SAVE_DPI = 110


def new_figure(**figure_kwargs: Any) -> Figure:
    """A figure on an Agg canvas, for files and pixel arrays only.

    Args:
        **figure_kwargs: :class:`matplotlib.figure.Figure`'s arguments (``figsize`` [in], ``layout``...).

    Returns:
        The figure; :func:`rgb_pixels` draws it into an array, :func:`save_figure` into a file.
    """
    figure = Figure(**figure_kwargs)
    FigureCanvasAgg(figure)
    return figure


def rgb_pixels(figure: Figure) -> np.ndarray:
    """Draw ``figure`` and return its pixels.

    Args:
        figure: a figure from :func:`new_figure`.

    Returns:
        The pixels, (height, width, 3) uint8, a copy.

    Raises:
        TypeError: the figure is not on an Agg canvas.
    """
    canvas = figure.canvas
    if not isinstance(canvas, FigureCanvasAgg):
        raise TypeError(f"rgb_pixels needs a figure from new_figure (an Agg canvas), got {type(canvas).__name__}")
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def save_figure(figure: Figure, path: Path) -> Path:
    """Write ``figure`` to ``path`` (the format from its suffix) at :data:`SAVE_DPI`.

    Args:
        figure: a figure from :func:`new_figure`.
        path: the file to write.

    Returns:
        ``path``.
    """
    figure.savefig(path, dpi=SAVE_DPI)
    return path
