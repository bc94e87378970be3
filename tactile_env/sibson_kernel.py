"""The compiled loops of the Sibson interpolation: each query's cavity, its stolen areas, and circle hits.

An insertion at 150 contacts recomputes about 230 queries with about 1,000 (query, triangle)
pairs; numpy spent most of that in per-call overhead on arrays that small (about 0.8 ms an
insertion, most of an env step). These loops, compiled by numba, do the same arithmetic in the
same order, so the values are those of the vectorised formulas bit for bit (checked by
``tests/test_sibson_kernel.py``). :mod:`tactile_env.reconstruction` holds the method and its
derivation; this module holds only its inner loops.

The arithmetic is written with scalar operations only and numba's defaults (no fast-math, so no
reassociation or fused multiply-adds), which is what keeps it equal to numpy's elementwise ops.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numba
import numpy as np

#: Coordinates given as floats or as arrays: the circumcentre is written once for both.
_Number = TypeVar("_Number", float, np.ndarray)


def circumcentre_offset(ax: _Number, ay: _Number, bx: _Number, by: _Number, cx: _Number, cy: _Number) -> tuple:
    """The circumcentre of triangles (a, b, c) less a, as (x, y), from coordinates: arrays or floats alike.

    Written with elementwise operations only, so that floats (a few triangles, in plain Python),
    arrays (numpy) and the compiled loops below give the same bits.
    """
    abx, aby, acx, acy = bx - ax, by - ay, cx - ax, cy - ay
    denominator = 2.0 * (abx * acy - aby * acx)
    ab2 = abx * abx + aby * aby
    ac2 = acx * acx + acy * acy
    return (acy * ab2 - aby * ac2) / denominator, (abx * ac2 - acx * ab2) / denominator


# The same function compiled for floats (the TypeVar would tell mypy nothing about the dispatcher).
compiled_circumcentre_offset: Callable[..., tuple[float, float]] = numba.njit(cache=True, error_model="numpy")(
    circumcentre_offset
)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _edge_point(
    boundary: bool, qx: float, qy: float, ax: float, ay: float, wx: float, wy: float
) -> tuple[float, float]:
    """X on the edge from a to w: the circumcentre of (q, a, w) where the edge bounds the cavity, else its midpoint."""
    if boundary:
        offset_x, offset_y = compiled_circumcentre_offset(qx, qy, ax, ay, wx, wy)
        return qx + offset_x, qy + offset_y
    return 0.5 * (ax + wx), 0.5 * (ay + wy)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _pair_weights(
    qx: float,
    qy: float,
    triangle: int,
    boundary_0: bool,
    boundary_1: bool,
    boundary_2: bool,
    points: np.ndarray,
    topology: np.ndarray,
    circles: np.ndarray,
    z: np.ndarray,
) -> tuple[float, float]:
    """One (query, cavity triangle) pair's share of Sibson's sums: sum_k A_k z_k and sum_k A_k.

    A_k is the quadrilateral (m_k, X_k+1, c, X_k+2) at vertex k of the triangle, as the module
    docstring of :mod:`tactile_env.reconstruction` derives it; ``boundary_k`` tells whether the
    edge opposite vertex k bounds the query's cavity. Written out vertex by vertex in scalars,
    since small arrays here would be allocated a thousand times an insertion.
    """
    v0, v1, v2 = topology[triangle, 0], topology[triangle, 1], topology[triangle, 2]
    x0, y0 = points[v0, 0], points[v0, 1]
    x1, y1 = points[v1, 0], points[v1, 1]
    x2, y2 = points[v2, 0], points[v2, 1]
    # Edge k runs from vertex k + 1 to vertex k + 2.
    ex0, ey0 = _edge_point(boundary_0, qx, qy, x1, y1, x2, y2)
    ex1, ey1 = _edge_point(boundary_1, qx, qy, x2, y2, x0, y0)
    ex2, ey2 = _edge_point(boundary_2, qx, qy, x0, y0, x1, y1)
    centre_x, centre_y = circles[triangle, 0], circles[triangle, 1]
    # At vertex k, edge (k, k+1) lies opposite vertex k + 2 and edge (k, k+2) opposite k + 1.
    area_0 = 0.5 * ((centre_x - 0.5 * (qx + x0)) * (ey1 - ey2) - (centre_y - 0.5 * (qy + y0)) * (ex1 - ex2))
    area_1 = 0.5 * ((centre_x - 0.5 * (qx + x1)) * (ey2 - ey0) - (centre_y - 0.5 * (qy + y1)) * (ex2 - ex0))
    area_2 = 0.5 * ((centre_x - 0.5 * (qx + x2)) * (ey0 - ey1) - (centre_y - 0.5 * (qy + y2)) * (ex0 - ex1))
    # numpy summed the three vertices' terms left to right: the same here.
    weighted = area_0 * z[v0] + area_1 * z[v1] + area_2 * z[v2]
    total = area_0 + area_1 + area_2
    return weighted, total


@numba.njit(cache=True, error_model="numpy")
def _circles_reaching_box(query_xy: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """The triangles, increasing, whose circumcircle comes within a rounding margin of the queries' bounding box."""
    low_x, low_y = query_xy[0, 0], query_xy[0, 1]
    high_x, high_y = low_x, low_y
    for q in range(1, len(query_xy)):
        low_x, low_y = min(low_x, query_xy[q, 0]), min(low_y, query_xy[q, 1])
        high_x, high_y = max(high_x, query_xy[q, 0]), max(high_y, query_xy[q, 1])
    scale = max(max(abs(low_x), abs(low_y)), max(abs(high_x), abs(high_y)))
    reaching = np.empty(len(circles), dtype=np.int64)
    count = 0
    for triangle in range(len(circles)):
        centre_x, centre_y, radius = circles[triangle, 0], circles[triangle, 1], circles[triangle, 2]
        gap_x = max(max(low_x - centre_x, centre_x - high_x), 0.0)
        gap_y = max(max(low_y - centre_y, centre_y - high_y), 0.0)
        reach = radius + 1e-6 * (scale + max(abs(centre_x), abs(centre_y)) + radius)
        if gap_x * gap_x + gap_y * gap_y <= reach * reach:
            reaching[count] = triangle
            count += 1
    return reaching[:count]


@numba.njit(cache=True, error_model="numpy")
def sibson_dense(
    query_xy: np.ndarray,
    points: np.ndarray,
    topology: np.ndarray,
    circles: np.ndarray,
    z: np.ndarray,
) -> np.ndarray:
    """Sibson values at queries off the sites and strictly inside the hull, each cavity found by testing every circle.

    A triangle is in a query's cavity when the query is strictly inside its circumcircle:
    ``|q|^2 - 2 q . c + (|c|^2 - r^2) < 0``, the in-circle test of the Bowyer-Watson insertion.
    Only the circles that reach the queries' bounding box are tested; the others are left out
    with a margin far above rounding, so the cavities are those of testing every circle.
    A query's pairs are summed in increasing triangle order.

    Args:
        query_xy: the queries (m, 2) [m], m >= 1.
        points: the sites (n, 2) [m].
        topology: per triangle (t, 6), its vertices counter-clockwise, then the triangle across
            the edge opposite each vertex (-1 on the hull).
        circles: per triangle (t, 4), circumcentre x, y [m], radius [m] and the centre's power [m^2].
        z: the values at the sites (n,).

    Returns:
        The values (m,).
    """
    candidates = _circles_reaching_box(query_xy, circles)
    values = np.empty(len(query_xy))
    in_cavity = np.zeros(len(topology) + 1, dtype=np.bool_)  # the last entry: "no triangle" (-1)
    members = np.empty(len(candidates), dtype=np.int64)
    for q in range(len(query_xy)):
        qx, qy = query_xy[q, 0], query_xy[q, 1]
        squared = qx * qx + qy * qy
        count = 0
        for triangle in candidates:
            power = squared - 2.0 * (qx * circles[triangle, 0] + qy * circles[triangle, 1]) + circles[triangle, 3]
            if power < 0.0:
                members[count] = triangle
                count += 1
                in_cavity[triangle] = True
        weighted_sum = 0.0
        total_sum = 0.0
        for i in range(count):
            triangle = members[i]
            weighted, total = _pair_weights(
                qx,
                qy,
                triangle,
                not in_cavity[topology[triangle, 3]],
                not in_cavity[topology[triangle, 4]],
                not in_cavity[topology[triangle, 5]],
                points,
                topology,
                circles,
                z,
            )
            weighted_sum += weighted
            total_sum += total
        for i in range(count):
            in_cavity[members[i]] = False
        values[q] = weighted_sum / total_sum
    return values


@numba.njit(cache=True, inline="always")
def _buckets_overlapped(
    centre_x: float, centre_y: float, radius: float, low: np.ndarray, cell: float, shape: np.ndarray
) -> tuple[int, int, int, int]:
    """The buckets (first and last along x, then along y) a circle's bounding box overlaps, clipped to the grid."""
    first_i = max(int(np.floor((centre_x - radius - low[0]) / cell)), 0)
    last_i = min(int(np.floor((centre_x + radius - low[0]) / cell)), shape[0] - 1)
    first_j = max(int(np.floor((centre_y - radius - low[1]) / cell)), 0)
    last_j = min(int(np.floor((centre_y + radius - low[1]) / cell)), shape[1] - 1)
    return first_i, last_i, first_j, last_j


@numba.njit(cache=True, error_model="numpy")
def sibson_sparse(
    query_xy: np.ndarray,
    order: np.ndarray,
    starts: np.ndarray,
    low: np.ndarray,
    cell: float,
    shape: np.ndarray,
    points: np.ndarray,
    topology: np.ndarray,
    circles: np.ndarray,
    z: np.ndarray,
) -> np.ndarray:
    """Sibson values at many queries (a whole grid): each triangle's circle meets only the queries of nearby buckets.

    Here a query is in a triangle's cavity when it lies in the closed circle,
    ``(x - cx)^2 + (y - cy)^2 <= r * r``; the triangles are visited in increasing order, so
    each query's pairs are summed in that order.

    Args:
        query_xy: the queries (m, 2) [m].
        order, starts, low, cell, shape: the queries in square buckets, as
            :func:`points_in_any_circle` takes them.
        points, topology, circles, z: as :func:`sibson_dense` takes them.

    Returns:
        The values (m,).
    """
    weighted_sum = np.zeros(len(query_xy))
    total_sum = np.zeros(len(query_xy))
    for triangle in range(len(topology)):
        centre_x, centre_y, radius = circles[triangle, 0], circles[triangle, 1], circles[triangle, 2]
        first_i, last_i, first_j, last_j = _buckets_overlapped(centre_x, centre_y, radius, low, cell, shape)
        for i in range(first_i, last_i + 1):
            for j in range(first_j, last_j + 1):
                bucket = i * shape[1] + j
                for position in range(starts[bucket], starts[bucket + 1]):
                    q = order[position]
                    qx, qy = query_xy[q, 0], query_xy[q, 1]
                    dx, dy = qx - centre_x, qy - centre_y
                    if dx * dx + dy * dy <= radius * radius:
                        weighted, total = _pair_weights(
                            qx,
                            qy,
                            triangle,
                            not _in_closed_circle(qx, qy, topology[triangle, 3], circles),
                            not _in_closed_circle(qx, qy, topology[triangle, 4], circles),
                            not _in_closed_circle(qx, qy, topology[triangle, 5], circles),
                            points,
                            topology,
                            circles,
                            z,
                        )
                        weighted_sum[q] += weighted
                        total_sum[q] += total
    return weighted_sum / total_sum


@numba.njit(cache=True, inline="always")
def _in_closed_circle(qx: float, qy: float, triangle: int, circles: np.ndarray) -> bool:
    """Whether (qx, qy) lies in the closed circumcircle of ``triangle`` (-1, no triangle: never)."""
    if triangle < 0:
        return False
    dx, dy = qx - circles[triangle, 0], qy - circles[triangle, 1]
    return dx * dx + dy * dy <= circles[triangle, 2] * circles[triangle, 2]


@numba.njit(cache=True)
def points_in_any_circle(
    points: np.ndarray,
    order: np.ndarray,
    starts: np.ndarray,
    low: np.ndarray,
    cell: float,
    shape: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
) -> np.ndarray:
    """The points, increasing, that lie in at least one closed circle, found through square buckets.

    A point is in when ``(x - cx)^2 + (y - cy)^2 <= r * r``.

    Args:
        points: the points (n, 2) [m].
        order: the points sorted by bucket (n,); bucket (i, j) is number ``i * shape[1] + j``.
        starts: where each bucket's points begin in ``order`` (buckets + 1,).
        low: the lower corner of bucket (0, 0) (2,) [m].
        cell: the buckets' side [m].
        shape: buckets along x and y (2,).
        centres: the circles' centres (c, 2) [m].
        radii: their radii (c,) [m].

    Returns:
        The indices of the points hit.
    """
    hit = np.zeros(len(points), dtype=np.bool_)
    for circle in range(len(centres)):
        centre_x, centre_y, radius = centres[circle, 0], centres[circle, 1], radii[circle]
        first_i, last_i, first_j, last_j = _buckets_overlapped(centre_x, centre_y, radius, low, cell, shape)
        for i in range(first_i, last_i + 1):
            for j in range(first_j, last_j + 1):
                bucket = i * shape[1] + j
                for position in range(starts[bucket], starts[bucket + 1]):
                    point = order[position]
                    dx, dy = points[point, 0] - centre_x, points[point, 1] - centre_y
                    if dx * dx + dy * dy <= radius * radius:
                        hit[point] = True
    return np.flatnonzero(hit)
