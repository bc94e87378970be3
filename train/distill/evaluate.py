"""The evaluation after every round: the round's explorer on the validation shapes and the held-out objects.

Each episode is the benchmark's (:func:`tactile_bench.runner.run_episode` with the agent
``learned:models/round<RR>.pt``, seeded with :func:`tactile_bench.runner.run_seed` of
:data:`EVALUATION_BASE_SEED`, the object and the run index), so the figures are those
``tactile-explore benchmark`` gives for the same explorer with its default seed; it reports the
RMSE at :attr:`DistillConfig.report_contacts`. The episodes do not depend on the run's seed: runs
of different seeds are scored on the same episodes, so their scores can be compared (the runs of
seed 0, the shipped ones among them, had these episodes before).

Two sets, with two uses:

- ``validation`` (``validation_objects``, train-family shapes never trained on): the one set the
  run selects on. The run ships the round of the lowest :func:`selection_score`, the mean RMSE
  over the report counts (about the area under the RMSE curve), averaged over the episodes.
- ``heldout`` (``eval_objects``: the test family and the paper's objects by default): reported
  after every round, never used for any choice.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from joblib import Parallel, delayed

from tactile_bench.runner import RunSpec, run_episode, run_seed
from train.distill.config import DistillConfig

VALIDATION, HELDOUT = "validation", "heldout"

#: The base seed of every evaluation episode, whatever the run's seed: ``tactile-explore
#: benchmark``'s default ``--seed``.
EVALUATION_BASE_SEED = 0


def _rmse_column(contacts: int) -> str:
    return f"rmse_mm_{contacts}"


def _episode(
    model: Path, object_spec: str, run: int, config: DistillConfig, set_name: str, round_index: int
) -> dict[str, Any]:
    """A worker's task: one benchmark episode of the model, with one torch thread."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        seed = run_seed(EVALUATION_BASE_SEED, object_spec, run)
        spec = RunSpec(
            object=object_spec,
            agent=f"learned:{model}",
            run=run,
            seed=seed,
            contacts=config.max_contacts,
            env_kwargs=dict(config.env_kwargs),
        )
        rows = run_episode(spec)
    finally:
        torch.set_num_threads(previous)
    row: dict[str, Any] = {"round": round_index, "set": set_name, "object": object_spec, "run": run, "seed": seed}
    row.update({_rmse_column(c): float(rows[c - 1]["rmse_mm"]) for c in config.report_contacts})
    row["start_rmse_mm"] = float(rows[0]["start_rmse_mm"])
    row["median_decision_ms"] = float(np.median([r["decision_ms"] for r in rows]))
    return row


def evaluate(
    model: Path,
    config: DistillConfig,
    round_index: int,
    n_jobs: int,
    should_stop: Callable[[], bool] = lambda: False,
) -> Iterator[dict[str, Any]]:
    """The episodes of both sets for one round's model, ``n_jobs`` at a time.

    Args:
        model: the round's explorer, ``models/round<RR>.pt``.
        config: the run's config (sets, runs per object, budget, env arguments, seed).
        round_index: the round, written into each row.
        n_jobs: joblib workers (1: in this process).
        should_stop: polled after each episode: True stops (the rest are abandoned).

    Yields:
        One row per episode, as they finish: round, set, object, run, seed, the RMSE at each
        report count (``rmse_mm_<n>``) [mm], the start RMSE [mm] and the median decision time [ms].
    """
    tasks = [(VALIDATION, obj, run) for obj in config.validation_objects for run in range(config.validation_runs)]
    tasks += [(HELDOUT, obj, run) for obj in config.eval_objects for run in range(config.eval_runs)]
    if not tasks:
        return
    jobs = (delayed(_episode)(model, obj, run, config, name, round_index) for name, obj, run in tasks)
    for row in Parallel(n_jobs=n_jobs, return_as="generator_unordered")(jobs):
        yield row
        if should_stop():
            return


def n_episodes(config: DistillConfig) -> int:
    """The episodes of one round's evaluation."""
    return len(config.validation_objects) * config.validation_runs + len(config.eval_objects) * config.eval_runs


def summary(rows: Sequence[Mapping[str, Any]], config: DistillConfig) -> dict[str, Any]:
    """The mean RMSE [mm] at each report count of the rows, and their count."""
    if not rows:
        return {"episodes": 0}
    means = {str(c): float(np.mean([row[_rmse_column(c)] for row in rows])) for c in config.report_contacts}
    return {"episodes": len(rows), "rmse_mm": means}


def selection_score(rows: Sequence[Mapping[str, Any]], config: DistillConfig) -> float:
    """The validation score of a round (lower is better): the mean RMSE over the report counts and the episodes [mm].

    Args:
        rows: the round's validation rows (never the held-out ones).
        config: the run's config.

    Returns:
        The score; NaN without rows.

    Raises:
        ValueError: a held-out row among them.
    """
    if any(row["set"] != VALIDATION for row in rows):
        raise ValueError("the selection reads validation episodes only")
    if not rows:
        return float("nan")
    return float(np.mean([[row[_rmse_column(c)] for c in config.report_contacts] for row in rows]))


def csv_columns(config: DistillConfig) -> list[str]:
    """The columns of ``evaluations.csv``."""
    return [
        "round",
        "set",
        "object",
        "run",
        "seed",
        *(_rmse_column(c) for c in config.report_contacts),
        "start_rmse_mm",
        "median_decision_ms",
    ]
