"""The training curve of a distillation run: what ``python -m train.plot runs/NAME`` draws for ``--algo distill``.

A distillation run has no stream of training episodes to plot against env steps; it has rounds
(behaviour cloning, then DAgger), each evaluated on the validation shapes, which pick the round
shipped, and on the held-out objects, which are only reported (``evaluations.csv``,
:mod:`train.distill.evaluate`). The figure has three panels:

- the mean RMSE [mm] against contacts of every round on the validation shapes;
- the same on the held-out objects;
- each round's fit: the Huber loss of its last gradient steps and on its held-out states
  (``rounds.json``), and its validation score [mm] (the mean of the first panel's points).
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from tactile_bench.figure_style import new_figure, series_colours
from train.distill.evaluate import HELDOUT, VALIDATION

#: The prefix of the RMSE columns of ``evaluations.csv``, followed by the contact count.
RMSE_PREFIX = "rmse_mm_"


def round_curves(evaluations_csv: Path) -> dict[str, dict[int, tuple[np.ndarray, np.ndarray]]]:
    """The mean RMSE against contacts of every round and set.

    Args:
        evaluations_csv: a run's ``evaluations.csv``.

    Returns:
        By set (``validation``, ``heldout``), then by round: the contact counts and the mean RMSE
        [mm] over the set's episodes at each.
    """
    with evaluations_csv.open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    counts = sorted(int(name[len(RMSE_PREFIX) :]) for name in (rows[0] if rows else {}) if name.startswith(RMSE_PREFIX))
    grouped: dict[tuple[str, int], list[list[float]]] = defaultdict(list)
    for row in rows:
        grouped[(row["set"], int(row["round"]))].append([float(row[f"{RMSE_PREFIX}{c}"]) for c in counts])
    curves: dict[str, dict[int, tuple[np.ndarray, np.ndarray]]] = defaultdict(dict)
    for (set_name, round_index), values in sorted(grouped.items()):
        curves[set_name][round_index] = (np.array(counts), np.mean(values, axis=0))
    return curves


def distill_curve_figure(run_dir: Path) -> Figure:
    """The three panels of the module docstring.

    Args:
        run_dir: the run directory (its ``evaluations.csv`` and ``rounds.json`` are read).

    Returns:
        The figure.
    """
    curves = round_curves(run_dir / "evaluations.csv")
    rounds = json.loads((run_dir / "rounds.json").read_text())
    round_indices = sorted(int(key) for key in rounds)
    colours = series_colours([f"round {r}" for r in round_indices])
    figure = new_figure(figsize=(13, 3.8), layout="constrained")
    validation_axis, heldout_axis, fit_axis = figure.subplots(1, 3)
    for axis, set_name, title in (
        (validation_axis, VALIDATION, "validation shapes (pick the round)"),
        (heldout_axis, HELDOUT, "held-out objects (reported only)"),
    ):
        for round_index, (counts, rmse_mm) in curves.get(set_name, {}).items():
            label = f"round {round_index}" + (" (cloning)" if round_index == 0 else " (DAgger)")
            axis.plot(counts, rmse_mm, "o-", color=colours[f"round {round_index}"], label=label)
        axis.set(xlabel="contacts", ylabel="mean RMSE [mm]", title=title)
        axis.legend()
    train_loss = [rounds[str(r)].get("train_loss", np.nan) for r in round_indices]
    held_loss = [rounds[str(r)].get("validation_loss", np.nan) for r in round_indices]
    score_mm = [rounds[str(r)].get("validation_score_mm", np.nan) for r in round_indices]
    fit_axis.plot(round_indices, train_loss, "o-", color="tab:blue", label="Huber loss, last steps")
    fit_axis.plot(round_indices, held_loss, "s--", color="tab:blue", label="Huber loss, held-out states")
    fit_axis.set(xlabel="round", ylabel="Huber loss [mm]", xticks=round_indices, title="the fit of each round")
    score_axis = fit_axis.twinx()
    score_axis.plot(round_indices, score_mm, "^-", color="tab:orange", label="validation score")
    score_axis.set_ylabel("validation score [mm]")
    lines = fit_axis.get_legend_handles_labels()
    score_lines = score_axis.get_legend_handles_labels()
    fit_axis.legend(lines[0] + score_lines[0], lines[1] + score_lines[1])
    for axis in (validation_axis, heldout_axis, fit_axis):
        axis.grid(alpha=0.3)
    return figure
