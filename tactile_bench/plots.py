"""The paper's figures from benchmark curves: Fig. 7 (RMSE against contacts) and Fig. 8 (where contacts fell)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile_bench.figure_style import new_figure, save_figure
from tactile_bench.summary import Curves, average_curves, object_labels


def plot_rmse_curves(curves: Curves, path: Path) -> Path:
    """Fig. 7: mean RMSE with a +-1 sample std band, one line per agent, one panel per object plus the average.

    Args:
        curves: the benchmark's curves.
        path: the image file to write.

    Returns:
        ``path``.
    """
    labels = object_labels(curves.objects)
    panels = [*curves.objects, "average"]
    columns = min(4, len(panels))
    rows = int(np.ceil(len(panels) / columns))
    figure = new_figure(figsize=(4.2 * columns, 3.3 * rows))
    axes = figure.subplots(rows, columns, squeeze=False, sharex=True)
    for axis, panel in zip(axes.ravel(), panels, strict=False):
        for agent in curves.agents:
            rmse = average_curves(curves, agent) if panel == "average" else curves.rmse_mm.get((panel, agent))
            if rmse is None:
                continue
            steps = np.arange(rmse.shape[1])
            mean = rmse.mean(axis=0)
            std = rmse.std(axis=0, ddof=1) if len(rmse) > 1 else np.zeros_like(mean)
            (line,) = axis.plot(steps, mean, label=agent, lw=1.6)
            axis.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2, lw=0)
        runs = {len(curves.run_ids[(panel, a)]) for a in curves.agents if (panel, a) in curves.run_ids}
        runs_text = f"n = {min(runs)}" if len(runs) == 1 else f"n = {min(runs)}-{max(runs)}" if runs else ""
        title = labels[panel] if panel != "average" else "average over objects"
        axis.set_title(f"{title} ({runs_text} runs)" if panel != "average" else title, fontsize=10)
        axis.set_xlabel("contacts")
        axis.set_ylabel("RMSE [mm]")
        axis.grid(alpha=0.3)
    for axis in axes.ravel()[len(panels) :]:
        axis.axis("off")
    axes.ravel()[0].legend()
    figure.suptitle("mean RMSE; band: ±1 sample std over runs (none for a single run)", fontsize=10)
    figure.tight_layout()
    return save_figure(figure, path)


def plot_contact_locations(curves: Curves, height_maps_m: dict[str, np.ndarray], extent_m: tuple[float, float],
                           path: Path, run: int = 0) -> Path:  # fmt: skip
    """Fig. 8: one run's contacts over each object's benchmark height map; a row per object, a column per agent.

    Args:
        curves: the benchmark's curves.
        height_maps_m: each object's benchmark surface, (N, N) [m] with x along the first axis;
            an object without one has no background.
        extent_m: the workspace's sides (x, y) [m].
        path: the image file to write.
        run: the index of the run shown (an agent with fewer runs shows its last).

    Returns:
        ``path``.
    """
    labels = object_labels(curves.objects)
    rows, columns = len(curves.objects), len(curves.agents)
    figure = new_figure(figsize=(3.2 * columns, 2.6 * rows))
    axes = figure.subplots(rows, columns, squeeze=False)
    for i, obj in enumerate(curves.objects):
        for j, agent in enumerate(curves.agents):
            axis = axes[i, j]
            height = height_maps_m.get(obj)
            if height is not None:
                axis.imshow(1000 * height.T, origin="lower", extent=(0, 1000 * extent_m[0], 0, 1000 * extent_m[1]),
                            cmap="Greys", vmin=0)  # fmt: skip
            contacts = curves.contacts_xy.get((obj, agent))
            if contacts:
                xy = 1000 * contacts[min(run, len(contacts) - 1)]
                axis.scatter(xy[:, 0], xy[:, 1], s=6, c="tab:red")
            axis.set_title(f"{labels[obj]} · {agent}", fontsize=9)
            axis.set_xticks([])
            axis.set_yticks([])
    figure.tight_layout()
    return save_figure(figure, path)
