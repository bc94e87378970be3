"""Surface reconstruction by natural-neighbour (Sibson) interpolation, and the RMSE metric.

The paper reconstructs surfaces with MATLAB's ``scatteredInterpolant(..., 'natural')``
(section V-A, footnote 2; Sibson 1981 [23]). This module computes the same interpolant
exactly, in numpy/scipy only:

    f(q) = sum_a A_a(q) z_a / sum_a A_a(q),

where A_a(q) is the area that the Voronoi cell of q would steal from the cell of data
point a if q were inserted into the Voronoi diagram.

How the stolen areas are computed
---------------------------------
Inserting q destroys the Delaunay triangles whose circumcircle contains q (the
Bowyer-Watson cavity). For a cavity vertex a, let T_1..T_k be the cavity triangles at a in
counter-clockwise order, T_j = (a, w_j, w_{j+1}), c_j their circumcentres. The stolen
region is the polygon (g_1, c_1, ..., c_k, g_{k+1}) with g_j the circumcentre of (q, a, w_j).
Because c_j, c_{j+1} and any point X_j on the bisector of a and w_{j+1} are collinear, and
the g_j all lie on the bisector of q and a (through m = (q + a) / 2), its area splits into
one quadrilateral per (cavity triangle, vertex):

    A_a = sum_j area(m, X_j, c_j, X_{j+1}),

with X = g (the circumcentre of q, a, w) on the edges (a, w) that bound the cavity and
X = the edge midpoint on interior edges. Both choices are finite whenever q is strictly
inside the convex hull and not on a data point, so the formula is exact and vectorises over
every (query, triangle) pair. Signed areas make obtuse triangles come out right.

Degenerate inputs
-----------------
- Duplicate points (closer than ``duplicate_tolerance_m``) are merged; their z is averaged.
- A query on a data point returns that point's z.
- Fewer than three distinct points, or all points collinear: one point gives a constant,
  collinear points give linear interpolation along their line (the query projected onto
  it, clamped to the end points), which is the limit of Sibson's interpolant there.
- Outside the convex hull Sibson's interpolant is undefined (the cell of q is unbounded);
  there the value is the linear interpolation at the nearest point of the hull boundary,
  which keeps the surface continuous. The environment never relies on this: it pads the
  data with points at table height just outside the workspace (the table prior,
  :func:`tactile_env.surface_estimate.table_prior_xy_m`), so every query lies strictly inside
  the hull.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Callable

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from tactile_env.bounded_cache import BoundedCache

DUPLICATE_TOLERANCE_M = 1e-9
#: Base states (query tree, triangulation, values of the base sites alone) by a hash of the query
#: grid and base sites. A process meets one per workspace, since every env and oracle of a
#: workspace pads with the same table prior; 16 (about 0.3 MB each, mostly the 80 x 80 query
#: grid's tree) leaves room for the few workspaces a process uses (a benchmark one, a test suite
#: a handful), while a stream of ever new workspaces can no longer grow it without bound.
_BASE_STATE_CACHE: BoundedCache[str, tuple] = BoundedCache(16)


def natural_neighbour(
    xy: np.ndarray,
    z: np.ndarray,
    query_xy: np.ndarray,
    *,
    duplicate_tolerance_m: float = DUPLICATE_TOLERANCE_M,
) -> np.ndarray:
    """Sibson natural-neighbour interpolation of scattered data.

    Args:
        xy: data sites, shape (n, 2).
        z: data values, shape (n,).
        query_xy: query points, shape (m, 2).
        duplicate_tolerance_m: sites closer than this are merged (z averaged).

    Returns:
        Interpolated values, shape (m,): exact Sibson inside the convex hull of the sites,
        see the module docstring for the hull's outside and for degenerate inputs.
    """
    xy, z, query_xy = _validated(xy, z, query_xy)
    xy, z = merge_duplicates(xy, z, duplicate_tolerance_m)
    if len(xy) == 1:
        return np.full(len(query_xy), z[0])
    try:
        triangulation = Delaunay(xy)
    except QhullError:
        return _collinear_interpolation(xy, z, query_xy)
    # Queries outside the hull, or on its boundary (where the Voronoi cell of q is unbounded
    # and Sibson's interpolant is the linear one along the hull edge), go to the boundary rule.
    # Only queries near the boundary or outside need it: the others are inside by any measure.
    scale_m = float(np.max(np.abs(xy)))
    near = np.flatnonzero(_inner_distance(triangulation, query_xy) <= duplicate_tolerance_m + 1e-9 * scale_m)
    inside = np.ones(len(query_xy), dtype=bool)
    values = np.zeros(len(query_xy))
    if len(near):
        boundary_values, boundary_distance = _hull_boundary_interpolation(triangulation, z, query_xy[near])
        # A query within 1e-9 of the hull is on it for the rule; farther out it is outside.
        inside[near] = (_inner_distance(triangulation, query_xy[near]) > 0.0) & (
            boundary_distance > duplicate_tolerance_m
        )
        values[near] = np.where(inside[near], 0.0, boundary_values)
    inside_indices = np.flatnonzero(inside)
    if len(inside_indices):
        values[inside_indices] = _TriangulationGeometry(triangulation).interpolate(
            z, query_xy[inside_indices], duplicate_tolerance_m
        )
    return values


def rmse_mm(surface_z_m: np.ndarray, reference_z_m: np.ndarray) -> float:
    """Root mean squared error between two surfaces sampled on the same grid.

    The paper's metric (section V-A, Fig. 7): both surfaces evaluated on the 80 x 80 query grid.

    Args:
        surface_z_m: one surface's heights [m].
        reference_z_m: the other's, of the same shape [m].

    Returns:
        The RMSE [mm].
    """
    difference_m = np.asarray(surface_z_m, dtype=float) - np.asarray(reference_z_m, dtype=float)
    return float(np.sqrt(np.mean(difference_m**2)) * 1000.0)


def merge_duplicates(
    xy: np.ndarray, z: np.ndarray, tolerance_m: float = DUPLICATE_TOLERANCE_M
) -> tuple[np.ndarray, np.ndarray]:
    """Merge sites closer than ``tolerance_m``, averaging their z; order of first occurrence is kept.

    Args:
        xy: the sites (n, 2) [m].
        z: their values (n,).
        tolerance_m: the distance under which two sites are one [m].

    Returns:
        The merged sites (k, 2) and their mean values (k,).
    """
    if len(xy) < 2:
        return xy, z
    pairs = cKDTree(xy).query_pairs(tolerance_m, output_type="ndarray")
    if len(pairs) == 0:
        return xy, z
    # Union-find over the close pairs, so chains of near-duplicates collapse to one site.
    parent = np.arange(len(xy))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in pairs:
        ri, rj = root(int(i)), root(int(j))
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = parent.copy()
    while True:  # every site's root, by pointer jumping
        jumped = parent[roots]
        if np.array_equal(jumped, roots):
            break
        roots = jumped
    keep, inverse = np.unique(roots, return_inverse=True)
    z_sum = np.bincount(inverse, weights=z)
    counts = np.bincount(inverse)
    return xy[keep], z_sum / counts


class IncrementalNaturalNeighbour:
    """Natural-neighbour surface on a fixed query grid, updated one site at a time.

    Adding a site only changes the interpolant at queries inside the circumcircles of the
    Delaunay triangles it destroys or creates, so only those queries are recomputed.
    The values equal :func:`natural_neighbour` of all sites so far (tested).

    Args:
        query_xy: the fixed query points, shape (m, 2) [m].
        base_xy: sites present from the start (e.g. the table prior), shape (k, 2), k >= 3,
            not collinear, with every query strictly inside their convex hull.
        base_z: their values, shape (k,).
    """

    def __init__(self, query_xy: np.ndarray, base_xy: np.ndarray, base_z: np.ndarray) -> None:
        self.query_xy = np.asarray(query_xy, dtype=float)
        self._base_xy = np.asarray(base_xy, dtype=float)
        self._base_z = np.asarray(base_z, dtype=float)
        self._xy = self._base_xy.copy()
        self._z_sum = self._base_z.copy()
        self._count = np.ones(len(self._base_z))
        # Every env of a process starts from the same base state: build it once.
        key = hashlib.sha1(b"".join(np.ascontiguousarray(a).tobytes() for a in (query_xy, base_xy, base_z))).hexdigest()
        base_state = _BASE_STATE_CACHE.get(key)
        if base_state is None:
            base_state = self._base_state_for()
            _BASE_STATE_CACHE.put(key, base_state)
        self._base_state = base_state
        self.reset()

    def _base_state_for(self) -> tuple:
        self._query_tree = cKDTree(self.query_xy)
        self._triangulate()
        _, boundary_distance = _hull_boundary_interpolation(self._triangulation, self._base_z, self.query_xy)
        if np.any(self._triangulation.find_simplex(self.query_xy) < 0) or np.any(
            boundary_distance <= DUPLICATE_TOLERANCE_M
        ):
            raise ValueError("every query point must lie strictly inside the convex hull of base_xy")
        self._values = np.zeros(len(self.query_xy))
        self._recompute(np.arange(len(self.query_xy)))
        return self._query_tree, self._triangulation, self._geometry, self._triangle_keys, self._values.copy()

    def reset(self) -> None:
        """Forget every added site: back to the base sites only."""
        self._xy = self._base_xy.copy()
        self._z_sum = self._base_z.copy()
        self._count = np.ones(len(self._base_z))
        self._query_tree, self._triangulation, self._geometry, self._triangle_keys, base_values = self._base_state
        self._values = base_values.copy()

    @property
    def values(self) -> np.ndarray:
        """The interpolated surface at the query points, shape (m,). Do not modify."""
        return self._values

    def add(self, xy: np.ndarray, z: float) -> np.ndarray:
        """Insert one site.

        Args:
            xy: the site (x, y) [m].
            z: its value [m].

        Returns:
            The indices of the queries recomputed.
        """
        xy = np.asarray(xy, dtype=float).reshape(2)
        dx, dy = self._xy[:, 0] - xy[0], self._xy[:, 1] - xy[1]
        squared = dx * dx + dy * dy
        nearest = int(np.argmin(squared))
        if np.sqrt(squared[nearest]) <= DUPLICATE_TOLERANCE_M:
            # A repeated site: the merged value is the mean, as in natural_neighbour.
            self._z_sum[nearest] += z
            self._count[nearest] += 1
            incident = np.any(self._triangulation.simplices == nearest, axis=1)
            affected = self._queries_in_circles(self._geometry.centres[incident], self._geometry.radii[incident])
            self._recompute(affected)
            return affected
        old_keys = self._triangle_keys
        old_centres, old_radii = self._geometry.centres, self._geometry.radii
        self._xy = np.vstack([self._xy, xy])
        self._z_sum = np.append(self._z_sum, z)
        self._count = np.append(self._count, 1.0)
        self._triangulate()
        new_keys = self._triangle_keys
        destroyed = ~_contained(old_keys, new_keys)
        created = ~_contained(new_keys, old_keys)
        centres = np.vstack([old_centres[destroyed], self._geometry.centres[created]])
        radii = np.concatenate([old_radii[destroyed], self._geometry.radii[created]])
        affected = self._queries_in_circles(centres, radii)
        self._recompute(affected)
        return affected

    def values_with(self, xy: np.ndarray, z: float) -> np.ndarray:
        """The surface that :meth:`add` of (xy, z) would give, leaving this surface unchanged.

        Args:
            xy: the site (x, y) [m].
            z: its value [m].

        Returns:
            The surface at the query points, (m,).
        """
        saved = (
            self._xy,
            self._z_sum.copy(),
            self._count.copy(),
            self._triangulation,
            self._geometry,
            self._triangle_keys,
        )
        saved_values = self._values.copy()
        try:
            self.add(xy, z)
            return self._values
        finally:
            self._xy, self._z_sum, self._count, self._triangulation, self._geometry, self._triangle_keys = saved
            self._values = saved_values

    def _triangulate(self) -> None:
        self._triangulation = Delaunay(self._xy)
        self._geometry = _TriangulationGeometry(self._triangulation)
        simplices = self._triangulation.simplices.astype(np.int64)
        smallest, largest = simplices.min(axis=1), simplices.max(axis=1)
        middle = simplices.sum(axis=1) - smallest - largest
        # Site indices only grow, so a fixed base keeps keys comparable across insertions.
        base = np.int64(1 << 20)
        self._triangle_keys = (smallest * base + middle) * base + largest

    def _queries_in_circles(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        if len(centres) == 0:
            return np.zeros(0, dtype=np.int64)
        hits = self._query_tree.query_ball_point(centres, radii * (1.0 + 1e-9) + 1e-12, return_sorted=False)
        if len(hits) == 0:
            return np.zeros(0, dtype=np.int64)
        return np.unique(np.fromiter(itertools.chain.from_iterable(hits), dtype=np.int64))

    def _recompute(self, affected: np.ndarray) -> None:
        if len(affected):
            z = self._z_sum / self._count
            self._values[affected] = self._geometry.interpolate(z, self.query_xy[affected], DUPLICATE_TOLERANCE_M)


def _contained(keys: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Whether each of ``keys`` is one of ``other`` (both 1-d integer arrays)."""
    ordered = np.sort(other)
    position = np.minimum(np.searchsorted(ordered, keys), len(ordered) - 1)
    return ordered[position] == keys


class _TriangulationGeometry:
    """Counter-clockwise simplices, neighbours and circumcircles of a Delaunay triangulation."""

    def __init__(self, triangulation: Delaunay) -> None:
        points = triangulation.points
        simplices = triangulation.simplices.copy()
        neighbours = triangulation.neighbors.copy()
        a, b, c = (points[simplices[:, k]] for k in range(3))
        clockwise = _cross(b - a, c - a) < 0
        # Swap vertices 1 and 2 (and the neighbours opposite them) to make every triangle CCW.
        simplices[clockwise, 1], simplices[clockwise, 2] = simplices[clockwise, 2], simplices[clockwise, 1].copy()
        neighbours[clockwise, 1], neighbours[clockwise, 2] = neighbours[clockwise, 2], neighbours[clockwise, 1].copy()
        self.points = points
        self.simplices = simplices
        self.neighbours = neighbours
        self.centres = _circumcentres(points[simplices[:, 0]], points[simplices[:, 1]], points[simplices[:, 2]])
        self.radii = np.linalg.norm(points[simplices[:, 0]] - self.centres, axis=1)
        self._centre_power = (self.centres**2).sum(axis=1) - self.radii**2

    def _nearest_site(self, query_xy: np.ndarray, tolerance_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Whether each query lies within ``tolerance_m`` of a site, and that site's index, per query.

        The distance is ``cKDTree.query``'s, ``sqrt(dx^2 + dy^2)``.
        """
        low, high = query_xy.min(axis=0) - 2.0 * tolerance_m, query_xy.max(axis=0) + 2.0 * tolerance_m
        candidates = np.flatnonzero(np.all((self.points >= low) & (self.points <= high), axis=1))
        if len(query_xy) * len(candidates) > 200_000:
            # The sites within twice the tolerance of each query, from buckets; then the test itself.
            query, site = _points_in_circles(self.points, query_xy, np.full(len(query_xy), 2.0 * tolerance_m))
            dx, dy = self.points[site, 0] - query_xy[query, 0], self.points[site, 1] - query_xy[query, 1]
            distance = np.sqrt(dx * dx + dy * dy)
            close = np.flatnonzero(distance <= tolerance_m)
            close = close[np.argsort(-distance[close], kind="stable")]  # the nearest is written last
            on_site = np.zeros(len(query_xy), dtype=bool)
            nearest = np.zeros(len(query_xy), dtype=np.int64)
            on_site[query[close]] = True
            nearest[query[close]] = site[close]
            return on_site, nearest
        if len(candidates) == 0:
            return np.zeros(len(query_xy), dtype=bool), np.zeros(len(query_xy), dtype=np.int64)
        # Few enough for every pair (the sites near the queries only): cheaper than a tree.
        sites = self.points[candidates]
        dx = sites[:, :1] - query_xy[:, 0]
        dy = sites[:, 1:] - query_xy[:, 1]
        squared = dx * dx + dy * dy
        nearest = np.argmin(squared, axis=0)
        return np.sqrt(squared[nearest, np.arange(len(query_xy))]) <= tolerance_m, candidates[nearest]

    def cavity_pairs(self, query_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray]]:
        """All (query index, triangle index) with the query inside the triangle's circumcircle.

        Pairs come query by query, each query's triangles in increasing order.

        Args:
            query_xy: the queries (m, 2).

        Returns:
            The query and triangle indices of the pairs, and the in-circle test of other triangles
            for the pairs' queries: given triangle indices (pairs, k) (-1: none), whether each
            pair's query lies in their circles, by the same test.
        """
        n_triangles = len(self.simplices)
        if len(query_xy) * n_triangles <= 4_000_000:
            # Only the circles that reach the queries' bounding box can hold one; the others are
            # left out with a margin far above rounding, so the mask is that of every triangle.
            low, high = query_xy.min(axis=0), query_xy.max(axis=0)
            scale = float(np.max(np.abs(np.concatenate([low, high]))))
            gap = np.maximum(np.maximum(low - self.centres, self.centres - high), 0.0)
            reach = self.radii + 1e-6 * (scale + np.abs(self.centres).max(axis=1) + self.radii)
            near = np.flatnonzero((gap**2).sum(axis=1) <= reach**2)
            centres = self.centres[near]
            # |q - c|^2 < r^2 expanded; written out rather than as a matrix product, because a
            # (m, 2) x (2, t) product gains nothing from BLAS threads and suffers from them.
            cross_term = query_xy[:, :1] * centres[None, :, 0] + query_xy[:, 1:] * centres[None, :, 1]
            power = (query_xy**2).sum(axis=1)[:, None] - 2.0 * cross_term + self._centre_power[near][None, :]
            # One more column, all False, for the triangles left out (and for "no triangle").
            inside = np.zeros((len(query_xy), len(near) + 1), dtype=bool)
            inside[:, :-1] = power < 0.0
            column_of_triangle = np.full(n_triangles + 1, len(near))
            column_of_triangle[near] = np.arange(len(near))
            query_index, column = np.nonzero(inside)

            def in_circle(triangle: np.ndarray) -> np.ndarray:
                return inside[query_index[:, None], column_of_triangle[triangle]]

            return query_index, near[column], in_circle
        triangle_index, query_index = _points_in_circles(query_xy, self.centres, self.radii)
        query_xy_pairs = query_xy[query_index]

        def in_circle_sparse(triangle: np.ndarray) -> np.ndarray:
            # The test of :func:`_points_in_circles` itself, on the other triangle's circle.
            other = np.maximum(triangle, 0)
            dx = query_xy_pairs[:, :1] - self.centres[other, 0]
            dy = query_xy_pairs[:, 1:] - self.centres[other, 1]
            return (triangle >= 0) & (dx * dx + dy * dy <= self.radii[other] * self.radii[other])

        return query_index, triangle_index, in_circle_sparse

    def interpolate(self, z: np.ndarray, query_xy: np.ndarray, duplicate_tolerance_m: float) -> np.ndarray:
        """Exact Sibson values at queries strictly inside the hull.

        Args:
            z: the values at the sites, (n_sites,).
            query_xy: the queries (k, 2) [m].
            duplicate_tolerance_m: a query this close to a site takes its value [m].

        Returns:
            The values, (k,).
        """
        values = np.empty(len(query_xy))
        on_site, nearest = self._nearest_site(query_xy, duplicate_tolerance_m)
        values[on_site] = z[nearest[on_site]]
        off_site = np.flatnonzero(~on_site)
        if len(off_site) == 0:
            return values
        queries = query_xy[off_site]
        # in_cavity(neighbour): whether the neighbour across an edge (-1: none) is in the same query's cavity.
        query_index, triangle_index, in_cavity = self.cavity_pairs(queries)
        # x and y apart, as (pairs, 3) arrays: column k is vertex k, or the edge opposite it.
        qx, qy = queries[query_index, :1], queries[query_index, 1:]
        vertices = self.simplices[triangle_index]
        corner_x, corner_y = self.points[vertices, 0], self.points[vertices, 1]
        # X on each edge k (opposite vertex k), on the bisector of its end points a and w: the
        # circumcentre of (q, a, w) where the edge bounds the cavity, else the edge's midpoint.
        ax, ay = corner_x[:, [1, 2, 0]], corner_y[:, [1, 2, 0]]
        wx, wy = corner_x[:, [2, 0, 1]], corner_y[:, [2, 0, 1]]
        boundary = ~in_cavity(self.neighbours[triangle_index])
        with np.errstate(divide="ignore", invalid="ignore"):  # the circumcentres of interior edges are unused
            circum_x, circum_y = _circumcentre_xy(qx, qy, ax, ay, wx, wy)
        edge_x = np.where(boundary, circum_x, 0.5 * (ax + wx))
        edge_y = np.where(boundary, circum_y, 0.5 * (ay + wy))
        # At vertex i, edge (i, i+1) lies opposite vertex i + 2 and edge (i, i+2) opposite i + 1.
        centre = self.centres[triangle_index]
        ux = centre[:, :1] - 0.5 * (qx + corner_x)
        uy = centre[:, 1:] - 0.5 * (qy + corner_y)
        vx = edge_x[:, [1, 2, 0]] - edge_x[:, [2, 0, 1]]
        vy = edge_y[:, [1, 2, 0]] - edge_y[:, [2, 0, 1]]
        stolen_area = 0.5 * (ux * vy - uy * vx)
        numerator = np.bincount(query_index, weights=(stolen_area * z[vertices]).sum(axis=1), minlength=len(queries))
        denominator = np.bincount(query_index, weights=stolen_area.sum(axis=1), minlength=len(queries))
        values[off_site] = numerator / denominator
        return values


def _points_in_circles(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (circle, point) with the point in the closed circle, circle by circle in order.

    A point is in when ``(x - cx)^2 + (y - cy)^2 <= r * r``, the test a ``cKDTree`` ball query
    makes. Candidates come from buckets about one median radius wide (:class:`_Buckets`).
    """
    if len(points) == 0 or len(centres) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return _Buckets(points, float(np.median(radii))).in_circles(centres, radii)


class _Buckets:
    """Points sorted into square buckets, for the points in many circles at once.

    Args:
        points: the points (n, 2), n >= 1.
        cell: the buckets' side, raised where needed so that there are about as many buckets
            as points or fewer, and at most 1024 along a side.
    """

    def __init__(self, points: np.ndarray, cell: float) -> None:
        self.points = points
        self.low = points.min(axis=0)
        self.extent = np.maximum(points.max(axis=0) - self.low, 1e-300)
        self.cell = max(
            cell, float(np.sqrt(self.extent[0] * self.extent[1] / len(points))), float(self.extent.max()) / 1024.0
        )
        self.shape = np.minimum(np.floor(self.extent / self.cell).astype(np.int64) + 1, 1024)
        bucket_xy = np.minimum(((points - self.low) / self.cell).astype(np.int64), self.shape - 1)
        bucket = bucket_xy[:, 0] * self.shape[1] + bucket_xy[:, 1]
        self.order = np.argsort(bucket, kind="stable")
        self.starts = np.searchsorted(bucket[self.order], np.arange(self.shape[0] * self.shape[1] + 1))

    def in_circles(self, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every (circle, point) with the point in the closed circle, circle by circle in order."""
        shape, low, cell = self.shape, self.low, self.cell
        # The buckets each circle's bounding box overlaps, clipped to the grid.
        first = np.clip(np.floor((centres - radii[:, None] - low) / cell).astype(np.int64), 0, shape - 1)
        last = np.clip(np.floor((centres + radii[:, None] - low) / cell).astype(np.int64), 0, shape - 1)
        span = last - first + 1
        outside = np.any((centres + radii[:, None] < low) | (centres - radii[:, None] > low + self.extent), axis=1)
        count = np.where(outside, 0, span[:, 0] * span[:, 1])
        circle = np.repeat(np.arange(len(centres)), count)
        local = np.arange(len(circle)) - np.repeat(np.cumsum(count) - count, count)
        column = span[circle, 1]
        cell_index = (first[circle, 0] + local // column) * shape[1] + first[circle, 1] + local % column
        # Then the points of each of those buckets.
        size = self.starts[cell_index + 1] - self.starts[cell_index]
        pair_circle = np.repeat(circle, size)
        offset = np.repeat(self.starts[cell_index] - (np.cumsum(size) - size), size)
        pair_point = self.order[np.arange(len(pair_circle)) + offset]
        dx = self.points[pair_point, 0] - centres[pair_circle, 0]
        dy = self.points[pair_point, 1] - centres[pair_circle, 1]
        hit = dx * dx + dy * dy <= radii[pair_circle] * radii[pair_circle]
        return pair_circle[hit], pair_point[hit]


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _circumcentres(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Circumcentres of triangles (a, b, c), each of shape (k, 2)."""
    ab, ac = b - a, c - a
    denominator = 2.0 * _cross(ab, ac)
    ab2 = (ab**2).sum(axis=1)
    ac2 = (ac**2).sum(axis=1)
    offset_x = (ac[:, 1] * ab2 - ab[:, 1] * ac2) / denominator
    offset_y = (ab[:, 0] * ac2 - ac[:, 0] * ab2) / denominator
    return a + np.column_stack([offset_x, offset_y])


def _circumcentre_xy(
    ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, cx: np.ndarray, cy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Circumcentres (x, y) of triangles (a, b, c) given by coordinate arrays: :func:`_circumcentres` term by term."""
    abx, aby, acx, acy = bx - ax, by - ay, cx - ax, cy - ay
    denominator = 2.0 * (abx * acy - aby * acx)
    ab2 = abx**2 + aby**2
    ac2 = acx**2 + acy**2
    return ax + (acy * ab2 - aby * ac2) / denominator, ay + (abx * ac2 - acx * ab2) / denominator


def _inner_distance(triangulation: Delaunay, query_xy: np.ndarray) -> np.ndarray:
    """Signed distance (m,) of queries to the hull's boundary lines: positive inside, negative outside.

    Inside a convex hull, the distance to its boundary is the smallest distance to its edges' lines.
    """
    edges = triangulation.convex_hull
    start, end = triangulation.points[edges[:, 0]], triangulation.points[edges[:, 1]]
    normal = np.column_stack([start[:, 1] - end[:, 1], end[:, 0] - start[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    centre = triangulation.points.mean(axis=0)
    normal *= np.where(((centre - start) * normal).sum(axis=1) < 0.0, -1.0, 1.0)[:, None]
    offset = (start * normal).sum(axis=1)
    # One row per edge, so that the minimum runs over rows.
    distance = normal[:, :1] * query_xy[:, 0] + normal[:, 1:] * query_xy[:, 1] - offset[:, None]
    return distance.min(axis=0)


def _hull_boundary_interpolation(
    triangulation: Delaunay, z: np.ndarray, query_xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation at the nearest point of the hull boundary, and the distance to it, each (m,)."""
    edges = triangulation.convex_hull  # (k, 2) site indices
    start, end = triangulation.points[edges[:, 0]], triangulation.points[edges[:, 1]]
    direction = end - start
    length2 = (direction**2).sum(axis=1)
    t = ((query_xy[:, None, :] - start[None]) * direction[None]).sum(axis=2) / length2[None]
    t = np.clip(t, 0.0, 1.0)
    closest = start[None] + t[..., None] * direction[None]
    squared = ((query_xy[:, None, :] - closest) ** 2).sum(axis=2)
    nearest_edge = np.argmin(squared, axis=1) if len(query_xy) else np.zeros(0, dtype=int)
    rows = np.arange(len(query_xy))
    t_best = t[rows, nearest_edge]
    values = (1.0 - t_best) * z[edges[nearest_edge, 0]] + t_best * z[edges[nearest_edge, 1]]
    return values, np.sqrt(squared[rows, nearest_edge])


def _collinear_interpolation(xy: np.ndarray, z: np.ndarray, query_xy: np.ndarray) -> np.ndarray:
    """Linear interpolation along the line of collinear sites, queries projected and clamped."""
    # The principal direction does not depend on which sites come first or last.
    centred = xy - xy.mean(axis=0)
    direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    coordinate = centred @ direction
    order = np.argsort(coordinate)
    query_coordinate = (query_xy - xy.mean(axis=0)) @ direction
    return np.interp(query_coordinate, coordinate[order], z[order])


def _validated(xy: np.ndarray, z: np.ndarray, query_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xy = np.asarray(xy, dtype=float)
    z = np.asarray(z, dtype=float)
    query_xy = np.asarray(query_xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"xy must have shape (n, 2), got {xy.shape}")
    if z.shape != (len(xy),):
        raise ValueError(f"z must have shape ({len(xy)},) to match xy, got {z.shape}")
    if query_xy.ndim != 2 or query_xy.shape[1] != 2:
        raise ValueError(f"query_xy must have shape (m, 2), got {query_xy.shape}")
    if len(xy) == 0:
        raise ValueError("natural_neighbour needs at least one data point, got none")
    for name, array in (("xy", xy), ("z", z), ("query_xy", query_xy)):
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} must be finite; it holds NaN or inf")
    return xy, z, query_xy
