"""From results.csv to the benchmark's numbers: RMSE curves and the summary table (JSON, Markdown)."""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHECKPOINTS = (25, 50, 100, 150)
AVERAGE = "average"


@dataclass
class Curves:
    """RMSE curves by (object, agent): arrays (n_runs, contacts + 1) [mm], column 0 the start RMSE."""

    rmse_mm: dict[tuple[str, str], np.ndarray]
    on_object: dict[tuple[str, str], np.ndarray]
    total_time_s: dict[tuple[str, str], np.ndarray]
    decision_ms: dict[tuple[str, str], np.ndarray]
    contacts_xy: dict[tuple[str, str], list[np.ndarray]]
    objects: list[str]
    agents: list[str]
    run_ids: dict[tuple[str, str], np.ndarray]


def load_curves(results_csv: Path) -> Curves:
    """Group the rows of results.csv into per-run curves; only complete runs are kept."""
    runs: dict[tuple[str, str, int], list[dict[str, str]]] = defaultdict(list)
    objects: list[str] = []
    agents: list[str] = []
    with Path(results_csv).open(newline="") as handle:
        for row in csv.DictReader(handle):
            runs[(row["object"], row["agent"], int(row["run"]))].append(row)
            if row["object"] not in objects:
                objects.append(row["object"])
            if row["agent"] not in agents:
                agents.append(row["agent"])
    grouped: dict[str, dict[tuple[str, str], list]] = {
        k: defaultdict(list) for k in ("rmse", "on", "time", "ms", "xy", "run")
    }
    lengths = {len(rows) for rows in runs.values()}
    contacts = max(lengths) if lengths else 0
    for (obj, agent, run), rows in sorted(runs.items()):
        if len(rows) != contacts:
            continue
        rows.sort(key=lambda r: int(r["step"]))
        rmse = [float(rows[0]["start_rmse_mm"])] + [float(r["rmse_mm"]) for r in rows]
        grouped["rmse"][(obj, agent)].append(rmse)
        grouped["on"][(obj, agent)].append([int(r["on_object"]) for r in rows])
        grouped["time"][(obj, agent)].append(np.cumsum([float(r["robot_time_s"]) for r in rows]))
        grouped["ms"][(obj, agent)].append([float(r["decision_ms"]) for r in rows])
        grouped["xy"][(obj, agent)].append(np.array([[float(r["x"]), float(r["y"])] for r in rows]))
        grouped["run"][(obj, agent)].append(run)
    as_arrays = {name: {k: np.array(v) for k, v in values.items()} for name, values in grouped.items() if name != "xy"}
    return Curves(
        rmse_mm=as_arrays["rmse"], on_object=as_arrays["on"], total_time_s=as_arrays["time"],
        decision_ms=as_arrays["ms"], contacts_xy=dict(grouped["xy"]), objects=objects, agents=agents,
        run_ids=as_arrays["run"],
    )  # fmt: skip


def average_curves(curves: Curves, agent: str) -> np.ndarray | None:
    """Per run index, the RMSE curve averaged over objects: (n_runs, contacts + 1).

    Only run indices finished on every object enter, matched by index (so by seed).
    """
    keys = [(obj, agent) for obj in curves.objects]
    if any(key not in curves.rmse_mm for key in keys):
        return None
    common = set.intersection(*(set(curves.run_ids[key].tolist()) for key in keys))
    if not common:
        return None
    chosen = sorted(common)
    per_object = [curves.rmse_mm[key][np.searchsorted(curves.run_ids[key], chosen)] for key in keys]
    return np.mean(per_object, axis=0)


def _first_reaching(curve: np.ndarray, target_mm: float) -> int | None:
    below = np.flatnonzero(curve[1:] <= target_mm)
    return int(below[0]) + 1 if len(below) else None


def summarise(curves: Curves, target_rmse_mm: float) -> dict:
    """Per object and agent, and over objects: RMSE at the checkpoints, AUC, share on the object, cost to target."""
    summary: dict = {"target_rmse_mm": target_rmse_mm, "objects": {}}
    for obj in [*curves.objects, AVERAGE]:
        entry = {}
        for agent in curves.agents:
            if obj == AVERAGE:
                rmse = average_curves(curves, agent)
                on = (
                    np.concatenate([curves.on_object[(o, agent)] for o in curves.objects]) if rmse is not None else None
                )
                # Robot time over all episodes of all objects (the same number of runs per object).
                per_object_times = [curves.total_time_s.get((o, agent)) for o in curves.objects]
                times = None if any(t is None for t in per_object_times) else np.concatenate(per_object_times)
            else:
                rmse = curves.rmse_mm.get((obj, agent))
                on = curves.on_object.get((obj, agent))
                times = curves.total_time_s.get((obj, agent))
            if rmse is None:
                continue
            contacts = rmse.shape[1] - 1
            stats = {"runs": len(rmse), "start_rmse_mm": float(rmse[:, 0].mean())}
            for n in sorted({*CHECKPOINTS, contacts}):  # the final RMSE always, whatever the budget
                if n <= contacts:
                    stats[f"rmse_at_{n}_mean"] = float(rmse[:, n].mean())
                    stats[f"rmse_at_{n}_std"] = float(rmse[:, n].std())
            # Area under the RMSE curve over contacts 0..N (trapezoids), in mm x contacts.
            area = np.trapezoid(rmse, axis=1) if hasattr(np, "trapezoid") else np.trapz(rmse, axis=1)
            stats["auc_mean"] = float(area.mean())
            stats["auc_std"] = float(area.std())
            stats["on_object_fraction"] = float(on.mean())
            reach = [_first_reaching(curve, target_rmse_mm) for curve in rmse]
            reached = [r for r in reach if r is not None]
            stats["runs_reaching_target"] = len(reached)
            stats["contacts_to_target_mean"] = float(np.mean(reached)) if reached else None
            if times is not None:
                stats["robot_time_total_s_mean"] = float(times[:, -1].mean())
            if times is not None and obj != AVERAGE:
                # Per object only: the average row's curves are means over objects, its times are not.
                reach_times = [float(times[i, r - 1]) for i, r in enumerate(reach) if r is not None]
                stats["robot_time_to_target_s_mean"] = float(np.mean(reach_times)) if reach_times else None
            decision = curves.decision_ms.get((obj, agent))
            if decision is not None:
                stats["decision_ms_median"] = float(np.median(decision))
            entry[agent] = stats
        summary["objects"][obj] = entry
    return summary


def markdown_table(summary: dict) -> str:
    """The summary as a Markdown table, one row per (object, agent)."""
    sample = next(iter(next(iter(summary["objects"].values())).values()))
    checkpoints = sorted(
        int(key.split("_")[2]) for key in sample if key.startswith("rmse_at_") and key.endswith("_mean")
    )
    target = summary["target_rmse_mm"]
    header = (
        ["object", "agent", "runs"] + [f"RMSE@{n} [mm]" for n in checkpoints]
        + ["AUC [mm·contacts]", "on object", f"contacts to {target:g} mm", "robot time, whole episode [s]"]
    )  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for obj, entry in summary["objects"].items():
        for agent, stats in entry.items():
            cells = [obj, agent, str(stats["runs"])]
            cells += [f"{stats[f'rmse_at_{n}_mean']:.2f} ± {stats[f'rmse_at_{n}_std']:.2f}" for n in checkpoints]
            cells.append(f"{stats['auc_mean']:.0f}")
            cells.append(f"{100 * stats['on_object_fraction']:.0f} %")
            to_target = stats["contacts_to_target_mean"]
            cells.append(
                f"{to_target:.0f} ({stats['runs_reaching_target']}/{stats['runs']})" if to_target else "not reached"
            )
            total_time = stats.get("robot_time_total_s_mean")
            cells.append(f"{total_time:.0f}" if total_time is not None else "")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_summary(curves: Curves, out: Path, target_rmse_mm: float) -> dict:
    summary = summarise(curves, target_rmse_mm)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(markdown_table(summary))
    return summary
