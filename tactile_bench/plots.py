"""The paper's figures from benchmark curves: Fig. 7 (RMSE against contacts) and Fig. 8 (where contacts fell).

Both are drawn from :class:`~tactile_bench.summary.Curves`, so they can be redrawn from a
benchmark's ``results.csv`` without running it again (:func:`draw_benchmark_figures`; the
``docs/make_figures.py`` script does that for every benchmark in ``docs/``).

- Fig. 7, :func:`plot_rmse_curves`: the mean RMSE over runs at each contact count, one line per
  agent (the same colour in every panel), one panel per object and one for the average over
  objects, and one legend for the figure. The band is the 95 % confidence interval of the mean,
  the BCa bootstrap of the summary tables (:func:`tactile_bench.statistics.bootstrap_ci`),
  computed at :data:`BAND_POINTS` contact counts at most and drawn straight between them; a
  single run has none. Each panel's title gives n, the runs per object.
- Fig. 8, :func:`plot_contact_locations`: the contacts of one run (its index and seed in the
  titles) over each object's benchmark surface, heights in a perceptually uniform colormap with
  a colourbar in mm, the object's outline, axes in mm.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from tactile_bench.figure_style import (
    CONTACT_COLOUR,
    SMALL_FONTSIZE,
    TITLE_FONTSIZE,
    add_colourbar,
    draw_height_map,
    draw_outline,
    new_figure,
    save_figure,
    series_colours,
    workspace_axes,
)
from tactile_bench.runner import run_seed, scan_kwargs
from tactile_bench.statistics import CONFIDENCE_LEVEL, bootstrap_ci
from tactile_bench.summary import AVERAGE, Curves, average_curves, object_labels
from tactile_env.ground_truth import scan_object_spec
from tactile_env.workspace import Workspace

#: The most contact counts at which Fig. 7's band is bootstrapped (about 3 ms each for 10 runs);
#: between them the band is drawn straight. A budget of up to 2 * BAND_POINTS - 2 contacts has it
#: at every other contact count or more often.
BAND_POINTS = 76


def band_contacts(n_columns: int) -> np.ndarray:
    """The contact counts at which Fig. 7's band is computed: evenly spread, the first and the last included.

    Args:
        n_columns: the columns of an RMSE curve (contacts + 1, column 0 the start).

    Returns:
        The column indices, increasing, at most :data:`BAND_POINTS` of them.
    """
    return np.unique(np.round(np.linspace(0, n_columns - 1, min(n_columns, BAND_POINTS))).astype(int))


def mean_confidence_band(rmse_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The 95 % BCa bootstrap interval of the mean RMSE at the contact counts of :func:`band_contacts`.

    Args:
        rmse_mm: the curves, (n_runs, contacts + 1) [mm].

    Returns:
        The contact counts (k,), and the interval's low and high ends (k,) [mm]; None for a single run.
    """
    if len(rmse_mm) < 2:
        return None
    columns = band_contacts(rmse_mm.shape[1])
    intervals = [bootstrap_ci(rmse_mm[:, column]) for column in columns]
    low = np.array([interval[0] for interval in intervals if interval is not None])
    high = np.array([interval[1] for interval in intervals if interval is not None])
    return columns, low, high


def _runs_text(curves: Curves, panel: str) -> str:
    """``n = 10`` (or ``n = 8-10`` where agents differ): the runs per object behind a panel of Fig. 7."""
    if panel == AVERAGE:
        counts = set()
        for agent in curves.agents:
            average = average_curves(curves, agent)
            if average is not None:
                counts.add(len(average))
    else:
        counts = {len(curves.run_ids[(panel, agent)]) for agent in curves.agents if (panel, agent) in curves.run_ids}
    if not counts:
        return "no runs"
    low, high = min(counts), max(counts)
    return f"n = {low} runs" if low == high else f"n = {low}-{high} runs"


def plot_rmse_curves(curves: Curves, path: Path) -> Path:
    """Write :func:`rmse_curves_figure` to ``path``.

    Args:
        curves: the benchmark's curves.
        path: the image file to write.

    Returns:
        ``path``.
    """
    return save_figure(rmse_curves_figure(curves), path)


def rmse_curves_figure(curves: Curves) -> Figure:
    """Fig. 7: mean RMSE with its 95 % confidence band, one line per agent, a panel per object and the average.

    Args:
        curves: the benchmark's curves.

    Returns:
        The figure.
    """
    labels = object_labels(curves.objects)
    colours = series_colours(curves.agents)
    panels = [*curves.objects, AVERAGE]
    columns = min(4, len(panels))
    rows = int(np.ceil(len(panels) / columns))
    figure = new_figure(figsize=(4.0 * columns, 3.0 * rows + 0.9), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False, sharex=True)
    handles: dict[str, Any] = {}
    for index, (axis, panel) in enumerate(zip(axes.ravel(), panels, strict=False)):
        for agent in curves.agents:
            rmse = average_curves(curves, agent) if panel == AVERAGE else curves.rmse_mm.get((panel, agent))
            if rmse is None:
                continue
            (handles[agent],) = axis.plot(np.arange(rmse.shape[1]), rmse.mean(axis=0), color=colours[agent], lw=1.5)
            band = mean_confidence_band(rmse)
            if band is not None:
                axis.fill_between(*band, color=colours[agent], alpha=0.2, lw=0)
        name = "average over objects" if panel == AVERAGE else labels[panel]
        axis.set_title(f"{name} ({_runs_text(curves, panel)})", fontsize=TITLE_FONTSIZE)
        if index % columns == 0:
            axis.set_ylabel("RMSE [mm]")
        axis.set_ylim(bottom=0.0)
        axis.grid(alpha=0.3)
        axis.tick_params(labelbottom=True)
    for axis in axes.ravel()[len(panels) :]:
        axis.axis("off")
    for axis in axes[-1]:
        axis.set_xlabel("contacts")
    for axis in axes[-2, len(panels) - (rows - 1) * columns :] if rows > 1 else ():
        axis.set_xlabel("contacts")  # the panels above an empty slot of the last row end their column
    figure.suptitle(
        f"Mean RMSE over runs; band: {100 * CONFIDENCE_LEVEL:g} % confidence interval of the mean "
        "(BCa bootstrap; none for a single run)",
        fontsize=10,
    )
    ordered = [agent for agent in curves.agents if agent in handles]
    figure.legend([handles[agent] for agent in ordered], ordered, loc="outside lower center",
                  ncols=min(len(ordered), 5), fontsize=SMALL_FONTSIZE + 1, frameon=False)  # fmt: skip
    return figure


def _shown_contacts(curves: Curves, obj: str, agent: str, run: int) -> np.ndarray | None:
    """The contacts (x, y) [m] of run index ``run`` of (``obj``, ``agent``), (contacts, 2); None if not finished."""
    run_ids = curves.run_ids.get((obj, agent))
    if run_ids is None or run not in run_ids:
        return None
    return curves.contacts_xy[(obj, agent)][int(np.flatnonzero(run_ids == run)[0])]


def plot_contact_locations(curves: Curves, height_maps_m: Mapping[str, np.ndarray], extent_m: tuple[float, float],
                           path: Path, run: int = 0, seeds: Mapping[str, int] | None = None) -> Path:  # fmt: skip
    """Write :func:`contact_locations_figure` to ``path``.

    Args:
        curves: the benchmark's curves.
        height_maps_m: each object's benchmark surface in run ``run``, (N, N) [m] (see the figure).
        extent_m: the workspace's sides (x, y) [m].
        path: the image file to write.
        run: the run index shown.
        seeds: the seed of run ``run`` on each object, for the titles; None: not stated.

    Returns:
        ``path``.
    """
    return save_figure(contact_locations_figure(curves, height_maps_m, extent_m, run, seeds), path)


def contact_locations_figure(curves: Curves, height_maps_m: Mapping[str, np.ndarray], extent_m: tuple[float, float],
                             run: int = 0, seeds: Mapping[str, int] | None = None) -> Figure:  # fmt: skip
    """Fig. 8: one run's contacts over each object's benchmark surface; a row per object, a column per agent.

    Every agent of an object met the same episode in run ``run`` (the benchmark shares seeds
    between agents), so one surface stands behind a row. A panel whose agent did not finish that
    run says so.

    Args:
        curves: the benchmark's curves.
        height_maps_m: each object's benchmark surface in run ``run``, (N, N) [m] on the query
            grid, x along the first axis; an object without one has no background.
        extent_m: the workspace's sides (x, y) [m].
        run: the run index shown.
        seeds: the seed of run ``run`` on each object, for the titles; None: not stated.

    Returns:
        The figure.
    """
    labels = object_labels(curves.objects)
    size_mm = (1000 * extent_m[0], 1000 * extent_m[1])
    rows, columns = len(curves.objects), len(curves.agents)
    panel_in = 2.5  # panel width [in]
    height_in = (0.92 * panel_in * size_mm[1] / size_mm[0] + 0.4) * rows + 0.7  # the colourbar narrows the panels
    figure = new_figure(figsize=(panel_in * columns + 1.2, height_in), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False, sharex=True, sharey=True)
    top_mm = max((1000 * float(np.max(h)) for h in height_maps_m.values() if np.size(h)), default=1.0)
    image: AxesImage | None = None
    for i, obj in enumerate(curves.objects):
        height = height_maps_m.get(obj)
        seed_text = f", seed {seeds[obj]}" if seeds is not None and obj in seeds else ""
        for j, agent in enumerate(curves.agents):
            axis: Axes = axes[i, j]
            if height is not None:
                image = draw_height_map(axis, 1000 * np.asarray(height), size_mm, top_mm)
                draw_outline(axis, 1000 * np.asarray(height), size_mm)
            xy = _shown_contacts(curves, obj, agent, run)
            if xy is not None:
                xy_mm = 1000 * xy
                axis.scatter(xy_mm[:, 0], xy_mm[:, 1], s=8, c=CONTACT_COLOUR, edgecolors="white", linewidths=0.3)
            else:
                axis.text(0.5, 0.5, f"run {run} not finished", transform=axis.transAxes, ha="center", va="center",
                          fontsize=SMALL_FONTSIZE, color="white" if height is not None else "black")  # fmt: skip
            workspace_axes(axis, size_mm, x_label=i == rows - 1, y_label=j == 0)
            axis.tick_params(labelsize=SMALL_FONTSIZE)
            title = f"{labels[obj]} · {agent}"
            axis.set_title(f"{title}\nrun {run}{seed_text}", fontsize=SMALL_FONTSIZE)
    if image is not None:
        shrink = min(0.9, 2.5 / rows)  # a colourbar about two panels long, 0.15 in wide
        add_colourbar(figure, image, axes, "height of the benchmark surface [mm]", shrink=shrink,
                      aspect=shrink * height_in / 0.15)  # fmt: skip
    figure.suptitle(
        f"Contacts (red) of run {run} of each agent over the benchmark surface; white: its outline "
        "1 mm above the table",
        fontsize=10,
    )
    return figure


def benchmark_height_maps_m(objects: list[str], seeds: Mapping[str, int],
                            env_kwargs: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    """Each object's benchmark surface as the env of a run scanned it, for the background of Fig. 8.

    Scanned as an env with the runs' arguments scans it after ``reset(seed=seeds[obj])``, the
    shown run's seed (which poses the object under ``random_pose``), from the disk cache where
    the runs left it, without building that env.

    Args:
        objects: the object specs.
        seeds: the seed of the shown run on each object.
        env_kwargs: the runs' env arguments (those the scan depends on are used).

    Returns:
        The surfaces by object spec, (N, N) [m] on the query grid, x along the first axis.
    """
    kwargs = scan_kwargs(dict(env_kwargs or {}))
    workspace = kwargs.get("workspace")
    n = (workspace if isinstance(workspace, Workspace) else Workspace()).query_grid_n
    return {obj: scan_object_spec(obj, seed=seeds[obj], **kwargs).surface_m.reshape(n, n) for obj in objects}


def draw_benchmark_figures(curves: Curves, out: Path, env_kwargs: Mapping[str, Any] | None = None, *,
                           base_seed: int = 0, run: int = 0) -> tuple[Path, Path]:  # fmt: skip
    """Both figures of a benchmark into ``out``: ``rmse_curves.png`` (Fig. 7) and ``contact_locations.png`` (Fig. 8).

    Args:
        curves: the benchmark's curves (:func:`tactile_bench.summary.load_curves` of its results.csv).
        out: the folder to write into.
        env_kwargs: the runs' env arguments (``--env-kwargs``; they set the workspace and the scan).
        base_seed: the benchmark's base seed (``--seed``), which gives each run's seed
            (:func:`tactile_bench.runner.run_seed`).
        run: the run index Fig. 8 shows.

    Returns:
        The two image files.
    """
    env_kwargs = dict(env_kwargs or {})
    seeds = {obj: run_seed(base_seed, obj, run) for obj in curves.objects}
    workspace = env_kwargs.get("workspace")
    workspace = workspace if isinstance(workspace, Workspace) else Workspace()
    rmse_png = plot_rmse_curves(curves, out / "rmse_curves.png")
    heights = benchmark_height_maps_m(curves.objects, seeds, env_kwargs)
    extent_m = (workspace.size_x_m, workspace.size_y_m)
    locations_png = plot_contact_locations(curves, heights, extent_m, out / "contact_locations.png", run, seeds)
    return rmse_png, locations_png
