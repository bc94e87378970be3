"""Compiled lookups of nearly coincident points: the pairs of duplicate sites, and the site under each query.

A whole scan's reconstruction asks both for about 2,200 sites and 6,400 queries with a tolerance
of 1e-9 m, where almost nothing is that close: a sweep over the points sorted by x answers in
a fraction of a millisecond what a KD-tree or buckets took milliseconds to build for.
:mod:`tactile_env.reconstruction` keeps the exact rules; these loops only find the candidates,
and say when a case must go back to them.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def pairs_within(xy: np.ndarray, order: np.ndarray, distance_m: float) -> np.ndarray:
    """Every pair of points within ``distance_m`` of each other, ``(x - x')^2 + (y - y')^2 <= d * d``.

    The test of ``cKDTree.query_pairs`` (squared distances against the squared radius).

    Args:
        xy: the points (n, 2) [m].
        order: their indices sorted by x.
        distance_m: the distance [m].

    Returns:
        The pairs (k, 2), each (lower index, higher index), in no particular order.
    """
    squared = distance_m * distance_m
    found = []
    for i in range(len(order)):
        a = order[i]
        for j in range(i + 1, len(order)):
            b = order[j]
            dx = xy[b, 0] - xy[a, 0]
            if dx > 2.0 * distance_m:  # sorted by x: no later point can be closer (margin for rounding)
                break
            dy = xy[b, 1] - xy[a, 1]
            if dx * dx + dy * dy <= squared:
                found.append((min(a, b), max(a, b)))
    pairs = np.empty((len(found), 2), dtype=np.int64)
    for k in range(len(found)):
        pairs[k, 0], pairs[k, 1] = found[k]
    return pairs


@numba.njit(cache=True)
def site_under_queries(
    sites: np.ndarray, order: np.ndarray, sorted_x: np.ndarray, query_xy: np.ndarray, tolerance_m: float
) -> tuple[bool, np.ndarray, np.ndarray]:
    """Per query, whether a site lies within ``tolerance_m`` (``sqrt(dx^2 + dy^2) <= tolerance``) and the nearest.

    Args:
        sites: the sites (n, 2) [m].
        order: their indices sorted by x; ``sorted_x`` their x in that order.
        sorted_x: see ``order``.
        query_xy: the queries (m, 2) [m].
        tolerance_m: the distance [m].

    Returns:
        Whether every query's nearest site is unique (False where two sites are equally near one
        query: the caller's exact rule must then decide), then per query whether a site is within
        the tolerance and which.
    """
    on_site = np.zeros(len(query_xy), dtype=np.bool_)
    nearest = np.zeros(len(query_xy), dtype=np.int64)
    for q in range(len(query_xy)):
        qx, qy = query_xy[q, 0], query_xy[q, 1]
        # The window in x is twice the tolerance, far above rounding; the test itself follows.
        position = np.searchsorted(sorted_x, qx - 2.0 * tolerance_m)
        best, best_site, tie = math.inf, -1, False
        while position < len(order) and sorted_x[position] <= qx + 2.0 * tolerance_m:
            site = order[position]
            dx, dy = sites[site, 0] - qx, sites[site, 1] - qy
            distance = math.sqrt(dx * dx + dy * dy)
            if distance <= tolerance_m:
                if distance < best:
                    best, best_site, tie = distance, site, False
                elif distance == best:
                    tie = True
            position += 1
        if tie:
            return False, on_site, nearest
        if best_site >= 0:
            on_site[q] = True
            nearest[q] = best_site
    return True, on_site, nearest
