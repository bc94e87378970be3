"""From results.csv to the benchmark's numbers: RMSE curves and the summary table (JSON, Markdown)."""

from __future__ import annotations

import csv
import io
import json
import math
import warnings
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tactile_bench.statistics import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    CONFIDENCE_LEVEL,
    bootstrap_ci,
    paired,
    paired_wilcoxon_p,
    sample_std,
)
from tactile_env.objects import MESH_SUFFIXES
from tactile_env.validation import check_integer

CHECKPOINTS = (25, 50, 100, 150)
AVERAGE = "average"


@dataclass
class Curves:
    """A benchmark's complete runs, by (object, agent), runs in the order of their index.

    Attributes:
        rmse_mm: RMSE curves, (n_runs, contacts + 1) [mm], column 0 the start RMSE.
        on_object: whether each contact touched the object, (n_runs, contacts) of 0 or 1.
        total_time_s: the robot time up to each contact, (n_runs, contacts) [s].
        decision_ms: the agent's time for each decision, (n_runs, contacts) [ms].
        contacts_xy: each run's contacts (x, y), (contacts, 2) [m].
        objects: the object specs, in the order of the file.
        agents: the agent specs, in the order of the file.
        run_ids: the run index of each row of the arrays, (n_runs,).
    """

    rmse_mm: dict[tuple[str, str], np.ndarray]
    on_object: dict[tuple[str, str], np.ndarray]
    total_time_s: dict[tuple[str, str], np.ndarray]
    decision_ms: dict[tuple[str, str], np.ndarray]
    contacts_xy: dict[tuple[str, str], list[np.ndarray]]
    objects: list[str]
    agents: list[str]
    run_ids: dict[tuple[str, str], np.ndarray]


def load_curves(results_csv: Path, contacts: int | None = None) -> Curves:
    """Group the rows of results.csv into per-run curves; only complete runs are kept.

    A run (object, agent, run) is complete if its steps are 1..N, each once, and all its
    numbers are finite. N is ``contacts`` (the benchmark's budget) when given; otherwise each
    run's own last step, and then every complete run must have the same N. Each run left out
    is named in a ``RuntimeWarning``.

    Args:
        results_csv: a benchmark's ``results.csv``.
        contacts: the benchmark's contact budget; None to take each run's own last step.

    Returns:
        The complete runs' curves.

    Raises:
        ValueError: ``results_csv`` is not a UTF-8 CSV with the benchmark's columns, ``contacts``
            is not a positive integer, or (``contacts`` not given) complete runs of different
            lengths are found.
    """
    if contacts is not None:
        check_integer("contacts", contacts, minimum=1)
    runs = _read_runs(Path(results_csv))
    steps_of: dict[tuple[str, str, str], int] = {}
    for key, rows in runs.items():
        problem = _run_problem(rows, contacts)
        if problem is None:
            steps_of[key] = len(rows)
        else:
            warnings.warn(f"{results_csv}: run {_run_name(key)} left out: {problem}", RuntimeWarning, stacklevel=2)
    if contacts is None and len(set(steps_of.values())) > 1:
        lengths = defaultdict(list)
        for key, n in steps_of.items():
            lengths[n].append(_run_name(key))
        found = "; ".join(f"{n} contacts: {', '.join(names)}" for n, names in sorted(lengths.items()))
        raise ValueError(
            f"{results_csv}: runs of different lengths ({found}); pass contacts=N, the benchmark's budget, "
            "to keep only the complete runs"
        )
    grouped: dict[str, dict[tuple[str, str], list]] = {
        k: defaultdict(list) for k in ("rmse", "on", "time", "ms", "xy", "run")
    }
    objects = list(dict.fromkeys(obj for obj, _, _ in steps_of))  # in the order of the file
    agents = list(dict.fromkeys(agent for _, agent, _ in steps_of))
    for obj, agent, run in sorted(steps_of, key=lambda key: (key[0], key[1], int(key[2]))):
        rows = runs[(obj, agent, run)]
        rows.sort(key=lambda r: int(r["step"]))
        rmse = [float(rows[0]["start_rmse_mm"])] + [float(r["rmse_mm"]) for r in rows]
        grouped["rmse"][(obj, agent)].append(rmse)
        grouped["on"][(obj, agent)].append([int(r["on_object"]) for r in rows])
        grouped["time"][(obj, agent)].append(np.cumsum([float(r["robot_time_s"]) for r in rows]))
        grouped["ms"][(obj, agent)].append([float(r["decision_ms"]) for r in rows])
        grouped["xy"][(obj, agent)].append(np.array([[float(r["x"]), float(r["y"])] for r in rows]))
        grouped["run"][(obj, agent)].append(int(run))
    as_arrays = {name: {k: np.array(v) for k, v in values.items()} for name, values in grouped.items() if name != "xy"}
    return Curves(
        rmse_mm=as_arrays["rmse"], on_object=as_arrays["on"], total_time_s=as_arrays["time"],
        decision_ms=as_arrays["ms"], contacts_xy=dict(grouped["xy"]), objects=objects, agents=agents,
        run_ids=as_arrays["run"],
    )  # fmt: skip


#: The columns the summary reads, besides object, agent and run.
_NUMERIC_COLUMNS = ("step", "x", "y", "rmse_mm", "start_rmse_mm", "on_object", "robot_time_s", "decision_ms")


def _read_runs(results_csv: Path) -> dict[tuple[str, str, str], list[dict[str, str]]]:
    """The rows of results.csv by (object, agent, run), in file order."""
    try:
        text = results_csv.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{results_csv} is not UTF-8 text (byte {error.start}: {error.reason})") from error
    reader = csv.DictReader(io.StringIO(text, newline=""))
    try:
        header = reader.fieldnames or []
        missing = [c for c in ("object", "agent", "run", *_NUMERIC_COLUMNS) if c not in header]
        if missing:
            raise ValueError(
                f"{results_csv} lacks the column(s) {', '.join(missing)}; is it a benchmark's results.csv?"
            )
        runs: dict[tuple[str, str, str], list[dict[str, str]]] = defaultdict(list)
        for row in reader:
            runs[(row["object"], row["agent"], row["run"])].append(row)
    except csv.Error as error:
        raise ValueError(f"{results_csv} is not CSV: {error}") from error
    return runs


def _run_problem(rows: list[dict[str, str]], contacts: int | None) -> str | None:
    """Why the rows of one run are not a complete run (None if they are)."""
    try:
        int(rows[0]["run"])
        steps = sorted(int(r["step"]) for r in rows)
        for row in rows:
            int(row["on_object"])
        finite = all(math.isfinite(float(r[c])) for r in rows for c in _NUMERIC_COLUMNS)
    except (TypeError, ValueError):  # TypeError: a short row, whose missing fields read as None
        return "a field is not a number"
    if not finite:
        return "a field is not a finite number"
    expected = contacts if contacts is not None else steps[-1]
    if steps != list(range(1, expected + 1)):
        counts = Counter(steps)
        repeated = sorted(step for step, n in counts.items() if n > 1)
        missing = sorted(set(range(1, expected + 1)) - set(counts))
        extra = sorted(step for step in counts if not 1 <= step <= expected)
        found = ", ".join(
            f"{label} {_steps_text(values)}"
            for label, values in (("repeated", repeated), ("missing", missing), ("outside", extra))
            if values
        )
        return f"its steps are not 1..{expected} once each ({found})"
    return None


def _steps_text(steps: list[int], limit: int = 8) -> str:
    shown = ", ".join(str(s) for s in steps[:limit])
    return shown + (f" and {len(steps) - limit} more" if len(steps) > limit else "")


def _run_name(key: tuple[str, str, str]) -> str:
    obj, agent, run = key
    return f"(object {obj!r}, agent {agent!r}, run {run})"


def object_labels(objects: list[str]) -> dict[str, str]:
    """How tables and plots name each object spec: a mesh file by its stem (``meshes/mug.obj`` -> ``mug``).

    Two files with the same stem keep their whole spec, so that no two objects share a name.

    Args:
        objects: the object specs.

    Returns:
        The label of each spec.
    """
    stems = {obj: Path(obj).stem if obj.lower().endswith(MESH_SUFFIXES) else obj for obj in objects}
    counts = Counter(stems.values())
    return {obj: stem if counts[stem] == 1 else obj for obj, stem in stems.items()}


def average_curves(curves: Curves, agent: str) -> np.ndarray | None:
    """Per run index, the RMSE curve averaged over objects: (n_runs, contacts + 1).

    Only run indices finished on every object enter, matched by index (so by seed).

    Args:
        curves: the benchmark's curves.
        agent: the agent spec.

    Returns:
        The averaged curves [mm]; None if the agent lacks an object or no run index is on every object.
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


def _per_run(curves: Curves, obj: str, agent: str, column: int) -> dict:
    """RMSE at contact ``column`` by pairing key: run index for one object, (object, run) for the average row."""
    if obj != AVERAGE:
        key = (obj, agent)
        return dict(zip(curves.run_ids[key].tolist(), curves.rmse_mm[key][:, column].tolist(), strict=True))
    # the runs the average row's mean is made of: those finished on every object
    keys = [(each, agent) for each in curves.objects]
    if any(key not in curves.rmse_mm for key in keys):
        return {}
    common = set.intersection(*(set(curves.run_ids[key].tolist()) for key in keys))
    values = {}
    for each, key in zip(curves.objects, keys, strict=True):
        runs, column_mm = curves.run_ids[key].tolist(), curves.rmse_mm[key][:, column].tolist()
        values.update({(each, run): v for run, v in zip(runs, column_mm, strict=True) if run in common})
    return values


def summarise(
    curves: Curves, target_rmse_mm: float, reference: str | None = None, env_kwargs: dict | None = None
) -> dict:
    """Per object and agent, and over objects: RMSE at the checkpoints, AUC, share on the object, cost to target.

    Every RMSE checkpoint has its mean, sample std (ddof = 1), 95 % bootstrap confidence interval
    of the mean and, for agents other than ``reference``, the paired Wilcoxon p-value against
    ``reference`` (:mod:`tactile_bench.statistics`). Runs are paired by run index (the seed) within
    an object, by (object, run) in the average row. ``None`` stands where a statistic is undefined
    (a single run, no reference).

    Args:
        curves: the benchmark's curves.
        target_rmse_mm: the RMSE of the contacts- and robot-time-to-target statistics [mm].
        reference: the agent the p-values compare with; None for no tests.
        env_kwargs: the runs' env arguments, recorded in the summary.

    Returns:
        The summary (what ``summary.json`` holds): statistics by object label (and ``average``), then agent.

    Raises:
        ValueError: ``reference`` has no complete runs.
    """
    if reference is not None and reference not in curves.agents:
        raise ValueError(f"reference agent {reference!r} has no complete runs; agents: {', '.join(curves.agents)}")
    summary: dict = {
        "target_rmse_mm": target_rmse_mm,
        "reference_agent": reference,
        "statistics": {
            "std": "sample standard deviation (ddof = 1)",
            "ci95": f"{100 * CONFIDENCE_LEVEL:g} % BCa bootstrap interval of the mean (scipy.stats.bootstrap, "
            f"{BOOTSTRAP_RESAMPLES} resamples, seed {BOOTSTRAP_SEED})",
            "p_vs_reference": "two-sided Wilcoxon signed-rank test (scipy.stats.wilcoxon), runs paired by seed "
            "within an object and by (object, seed) in the average row",
        },
        "env_kwargs": dict(env_kwargs or {}),
        "object_specs": {},
        "objects": {},
    }
    labels = object_labels(curves.objects)
    for obj in [*curves.objects, AVERAGE]:
        entry: dict[str, dict[str, Any]] = {}
        for agent in curves.agents:
            rmse = average_curves(curves, agent) if obj == AVERAGE else curves.rmse_mm.get((obj, agent))
            if rmse is None:
                continue
            times: np.ndarray | None
            if obj == AVERAGE:
                on = np.concatenate([curves.on_object[(o, agent)] for o in curves.objects])
                # Robot time over all episodes of all objects (the same number of runs per object).
                per_object_times = [curves.total_time_s.get((o, agent)) for o in curves.objects]
                known_times = [t for t in per_object_times if t is not None]
                times = np.concatenate(known_times) if len(known_times) == len(per_object_times) else None
            else:
                on = curves.on_object[(obj, agent)]
                times = curves.total_time_s.get((obj, agent))
            contacts = rmse.shape[1] - 1
            stats: dict[str, Any] = {"runs": len(rmse), "start_rmse_mm": float(rmse[:, 0].mean())}
            # the agent the p-values compare with, if it has runs here
            compared_with = reference if reference is not None and agent != reference else None
            if obj != AVERAGE and (obj, reference) not in curves.rmse_mm:
                compared_with = None
            for n in sorted({*CHECKPOINTS, contacts}):  # the final RMSE always, whatever the budget
                if n <= contacts:
                    stats[f"rmse_at_{n}_mean"] = float(rmse[:, n].mean())
                    stats[f"rmse_at_{n}_std"] = sample_std(rmse[:, n])
                    interval = bootstrap_ci(rmse[:, n])
                    stats[f"rmse_at_{n}_ci95"] = None if interval is None else list(interval)
                    if compared_with is not None:
                        mine, theirs = paired(_per_run(curves, obj, agent, n), _per_run(curves, obj, compared_with, n))
                        stats[f"rmse_at_{n}_pairs"] = len(mine)
                        stats[f"rmse_at_{n}_p_vs_reference"] = paired_wilcoxon_p(mine, theirs)
            # Area under the RMSE curve over contacts 0..N (trapezoids), in mm x contacts.
            area = (
                np.trapezoid(rmse, axis=1)
                if hasattr(np, "trapezoid")
                # numpy < 2 only; numpy 2's stubs, which mypy reads, no longer declare trapz
                else np.trapz(rmse, axis=1)  # type: ignore[attr-defined]
            )
            stats["auc_mean"] = float(area.mean())
            stats["auc_std"] = sample_std(area)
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
        label = labels.get(obj, obj)
        summary["objects"][label] = entry
        if obj != AVERAGE:
            summary["object_specs"][label] = obj
    return summary


def _mean_and_spread(mean: float, std: float | None) -> str:
    return f"{mean:.2f} ± {std:.2f}" if std is not None else f"{mean:.2f} ± n/a"


def _p_value(p: float | None) -> str:
    if p is None:
        return "n/a"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def markdown_table(summary: dict) -> str:
    """The summary as Markdown: the main table (mean ± sample std), then the confidence intervals and p-values.

    Args:
        summary: a summary from :func:`summarise`.

    Returns:
        The two tables with their notes.
    """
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
            cells += [_mean_and_spread(stats[f"rmse_at_{n}_mean"], stats[f"rmse_at_{n}_std"]) for n in checkpoints]
            cells.append(f"{stats['auc_mean']:.0f}")
            cells.append(f"{100 * stats['on_object_fraction']:.0f} %")
            to_target = stats["contacts_to_target_mean"]
            cells.append(
                f"{to_target:.0f} ({stats['runs_reaching_target']}/{stats['runs']})" if to_target else "not reached"
            )
            total_time = stats.get("robot_time_total_s_mean")
            cells.append(f"{total_time:.0f}" if total_time is not None else "")
            lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("mean ± sample std (ddof = 1) over runs; n/a for a single run.")
    lines.append("")
    reference = summary.get("reference_agent")
    header = ["object", "agent"] + [f"95 % CI @{n} [mm]" for n in checkpoints]
    if reference is not None:
        header += [f"p vs {reference} @{n}" for n in checkpoints]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for obj, entry in summary["objects"].items():
        for agent, stats in entry.items():
            cells = [obj, agent]
            for n in checkpoints:
                interval = stats[f"rmse_at_{n}_ci95"]
                cells.append("n/a" if interval is None else f"[{interval[0]:.2f}, {interval[1]:.2f}]")
            if reference is not None:
                cells += [
                    "ref." if agent == reference else _p_value(stats.get(f"rmse_at_{n}_p_vs_reference"))
                    for n in checkpoints
                ]
            lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "95 % BCa bootstrap interval of the mean; p: two-sided Wilcoxon signed-rank test against the reference,"
        " runs paired by seed (by object and seed in the average row)."
    )
    return "\n".join(lines) + "\n"


def write_summary(
    curves: Curves, out: Path, target_rmse_mm: float, reference: str | None = None, env_kwargs: dict | None = None
) -> dict:
    """:func:`summarise` the curves into ``out/summary.json`` and, as :func:`markdown_table`, ``out/summary.md``.

    Args:
        curves: the benchmark's curves.
        out: the output folder.
        target_rmse_mm: the RMSE of the to-target statistics [mm].
        reference: the agent the p-values compare with; None for no tests.
        env_kwargs: the runs' env arguments, recorded in the summary.

    Returns:
        The summary.
    """
    summary = summarise(curves, target_rmse_mm, reference, env_kwargs)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(markdown_table(summary))
    return summary
