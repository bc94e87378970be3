"""The one matplotlib setup of the project's figures: drawn off-screen by Agg, saved at one resolution.

A figure is made here as a :class:`matplotlib.figure.Figure` on an Agg canvas, outside pyplot
(matplotlib's advice for figures written to files): nothing selects a backend for the whole
process, so a display is never needed and a notebook that calls the benchmark keeps its own
backend, and no pyplot state holds the figure, so there is nothing to close.

The shared look of the maps over the workspace (the benchmark figures and the episode video)
lives here too: heights in a perceptually uniform colormap (:data:`HEIGHT_CMAP`) from 0 mm,
always with a colourbar in mm; the object's outline as the contour :data:`OUTLINE_HEIGHT_MM`
above the table; axes in mm with fixed limits, the whole workspace, so that no frame or panel
autoscales to what happens to be drawn in it; one colour per agent in every panel.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colorbar import Colorbar
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

#: The resolution of every saved figure [dots per inch].
SAVE_DPI = 110

#: The colormap of heights: perceptually uniform, and readable in grey and with colour-blindness.
HEIGHT_CMAP = "viridis"

#: The colormap of an agent's decision map (another uniform one, so it is not read as a height).
SCORE_CMAP = "magma"

#: The height of the object's outline above the table [mm]: the contour of the surface there.
OUTLINE_HEIGHT_MM = 1.0

#: Font sizes [pt]: panel titles, and the ticks and labels of small panels.
TITLE_FONTSIZE = 9
SMALL_FONTSIZE = 8

#: Colours of the contacts drawn over a height map, and of the object's outline.
CONTACT_COLOUR = "tab:red"
OUTLINE_COLOUR = "white"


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


def series_colours(names: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """One colour per series (an agent), the same in every panel of a figure whatever a panel lacks.

    Args:
        names: the series, in legend order.

    Returns:
        An RGBA colour for each name: matplotlib's ``tab10`` for up to ten, ``tab20`` beyond.
    """
    palette = colormaps["tab10" if len(names) <= 10 else "tab20"]
    return {name: palette(i % palette.N) for i, name in enumerate(names)}


def workspace_axes(axis: Axes, size_mm: tuple[float, float], *, x_label: bool = True, y_label: bool = True) -> None:
    """Axes over the whole workspace: x and y in mm with ticks, equal aspect, fixed limits.

    The limits are set, not autoscaled, so a panel shows the workspace however little is drawn in it.

    Args:
        axis: the axes.
        size_mm: the workspace's sides (x, y) [mm]; the limits are 0 to each.
        x_label: label the x axis (``x [mm]``); False for an inner panel of a grid.
        y_label: label the y axis (``y [mm]``).
    """
    axis.set_xlim(0.0, size_mm[0])
    axis.set_ylim(0.0, size_mm[1])
    axis.set_autoscale_on(False)
    axis.set_aspect("equal")
    if x_label:
        axis.set_xlabel("x [mm]")
    if y_label:
        axis.set_ylabel("y [mm]")


def grid_extent_mm(size_mm: tuple[float, float], shape: tuple[int, int]) -> tuple[float, float, float, float]:
    """The ``imshow`` extent of a map sampled at ``linspace(0, size, n)`` per axis: pixels centred on the samples.

    Args:
        size_mm: the workspace's sides (x, y) [mm].
        shape: the map's shape (n_x, n_y), x along the first axis.

    Returns:
        (left, right, bottom, top) [mm].
    """
    half_x = 0.5 * size_mm[0] / max(shape[0] - 1, 1)
    half_y = 0.5 * size_mm[1] / max(shape[1] - 1, 1)
    return -half_x, size_mm[0] + half_x, -half_y, size_mm[1] + half_y


def draw_height_map(axis: Axes, height_mm: np.ndarray, size_mm: tuple[float, float], vmax_mm: float) -> AxesImage:
    """A height map over the workspace in :data:`HEIGHT_CMAP`, from the table (0 mm) to ``vmax_mm``.

    Args:
        axis: the axes.
        height_mm: the heights, (n_x, n_y) [mm] on ``linspace(0, size, n)`` per axis, x along the first axis.
        size_mm: the workspace's sides (x, y) [mm].
        vmax_mm: the height of the top of the colour scale [mm] (shared by the panels of one colourbar).

    Returns:
        The image, for :func:`add_colourbar`.
    """
    height_mm = np.asarray(height_mm, dtype=float)
    return axis.imshow(height_mm.T, origin="lower", extent=grid_extent_mm(size_mm, height_mm.shape),
                       cmap=HEIGHT_CMAP, vmin=0.0, vmax=max(vmax_mm, 1e-3), interpolation="nearest")  # fmt: skip


def draw_outline(axis: Axes, height_mm: np.ndarray, size_mm: tuple[float, float]) -> None:
    """The object's outline: the contour of a surface :data:`OUTLINE_HEIGHT_MM` above the table.

    Nothing is drawn for a surface that never rises that high (an empty table).

    Args:
        axis: the axes.
        height_mm: the surface, (n_x, n_y) [mm] on ``linspace(0, size, n)`` per axis, x along the first axis.
        size_mm: the workspace's sides (x, y) [mm].
    """
    height_mm = np.asarray(height_mm, dtype=float)
    if not np.nanmax(height_mm, initial=0.0) > OUTLINE_HEIGHT_MM:
        return
    x_mm = np.linspace(0.0, size_mm[0], height_mm.shape[0])
    y_mm = np.linspace(0.0, size_mm[1], height_mm.shape[1])
    axis.contour(x_mm, y_mm, height_mm.T, levels=[OUTLINE_HEIGHT_MM], colors=OUTLINE_COLOUR, linewidths=0.8)


def add_colourbar(figure: Figure, mappable: ScalarMappable, axes: Axes | Sequence[Axes] | np.ndarray, label: str,
                  *, shrink: float = 0.9, aspect: float = 20.0) -> Colorbar:  # fmt: skip
    """A thin colourbar beside ``axes`` (one panel, or the panels that share the scale), labelled with its unit.

    Args:
        figure: the figure.
        mappable: what the colours map (an image from :func:`draw_height_map`).
        axes: the panel or panels whose room the colourbar takes.
        label: the quantity and its unit, ``"height [mm]"``.
        shrink: its length, as a fraction of the height of ``axes``.
        aspect: its length over its width.

    Returns:
        The colourbar.
    """
    colourbar = figure.colorbar(mappable, ax=axes, label=label, shrink=shrink, aspect=aspect)
    colourbar.ax.tick_params(labelsize=SMALL_FONTSIZE)
    return colourbar
