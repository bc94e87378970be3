"""The statistics of the benchmark tables: sample spread, bootstrap confidence intervals, paired tests.

- Spread is the sample standard deviation (ddof = 1), undefined (``None``) for a single run.
- The 95 % confidence interval of a mean is scipy's bias-corrected and accelerated bootstrap
  (``scipy.stats.bootstrap``, method BCa), from a generator seeded by :data:`BOOTSTRAP_SEED`,
  so the same runs always give the same interval.
- Agents are compared by the two-sided Wilcoxon signed-rank test on paired runs
  (``scipy.stats.wilcoxon``): runs are paired by seed, which the benchmark shares between
  agents, so both agents met the same episode (the same shape, pose and noise draws).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any, Protocol, TypeVar

import numpy as np
from scipy import stats


class _Sortable(Protocol):
    def __lt__(self, other: Any, /) -> bool: ...


#: A pairing key: a run index, or an (object, run) pair; the keys are sorted.
Key = TypeVar("Key", bound=_Sortable)

CONFIDENCE_LEVEL = 0.95
BOOTSTRAP_SEED = 0
BOOTSTRAP_RESAMPLES = 9999


def sample_std(values: np.ndarray) -> float | None:
    """The sample standard deviation (ddof = 1) of ``values``.

    Args:
        values: the sample, (n,).

    Returns:
        The standard deviation; ``None`` when n < 2.
    """
    values = np.asarray(values, dtype=float)
    return float(np.std(values, ddof=1)) if len(values) >= 2 else None


def bootstrap_ci(values: np.ndarray, confidence_level: float = CONFIDENCE_LEVEL) -> tuple[float, float] | None:
    """The BCa bootstrap confidence interval (low, high) of the mean of ``values`` (n,); ``None`` when n < 2.

    When every value is the same the interval is that value: a bootstrap has nothing to resample.

    Args:
        values: the sample, (n,).
        confidence_level: the interval's coverage, in (0, 1).

    Returns:
        The interval; ``None`` when n < 2.
    """
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return None
    if np.ptp(values) == 0.0:
        return float(values[0]), float(values[0])
    with warnings.catch_warnings():
        # BCa's acceleration is undefined for some tiny or tied samples; the percentile interval stands in then
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        low, high = _bootstrap(values, confidence_level, "BCa")
        if not (np.isfinite(low) and np.isfinite(high)):
            low, high = _bootstrap(values, confidence_level, "percentile")
    return float(low), float(high)


def _bootstrap(values: np.ndarray, confidence_level: float, method: str) -> tuple[float, float]:
    """scipy's bootstrap interval of the mean by ``method`` (``BCa`` or ``percentile``), from the fixed seed."""
    result = stats.bootstrap(
        (values,),
        np.mean,
        confidence_level=confidence_level,
        n_resamples=BOOTSTRAP_RESAMPLES,
        method=method,
        random_state=np.random.default_rng(BOOTSTRAP_SEED),
    )
    return result.confidence_interval.low, result.confidence_interval.high


def paired_wilcoxon_p(values: np.ndarray, reference: np.ndarray) -> float | None:
    """Two-sided Wilcoxon signed-rank p-value of paired samples.

    Pairs that are exactly equal are dropped (scipy's ``zero_method="wilcox"``); when all are,
    the two agents did the same and p = 1.

    Args:
        values: one agent's sample, (n,).
        reference: the reference agent's sample, (n,), paired with ``values`` by position.

    Returns:
        The p-value; ``None`` when n < 2.

    Raises:
        ValueError: the samples differ in shape.
    """
    values, reference = np.asarray(values, dtype=float), np.asarray(reference, dtype=float)
    if values.shape != reference.shape:
        raise ValueError(f"paired samples must have the same shape, got {values.shape} and {reference.shape}")
    if len(values) < 2:
        return None
    if np.all(values == reference):
        return 1.0
    return float(stats.wilcoxon(values, reference, zero_method="wilcox", alternative="two-sided").pvalue)


def paired(values: Mapping[Key, float], reference: Mapping[Key, float]) -> tuple[np.ndarray, np.ndarray]:
    """The values at the pairing keys (run indices, or (object, run) pairs) both have, in key order.

    Args:
        values: one agent's values by key.
        reference: the reference agent's values by key.

    Returns:
        The two samples, (n,) each, paired by position.
    """
    keys = sorted(set(values) & set(reference))
    return np.array([values[k] for k in keys]), np.array([reference[k] for k in keys])
