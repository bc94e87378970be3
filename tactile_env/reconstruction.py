"""Surface reconstruction by natural-neighbour (Sibson) interpolation, and the RMSE metric.

The paper reconstructs surfaces with MATLAB's ``scatteredInterpolant(..., 'natural')``
(section V-A, footnote 2; Sibson 1981 [23]). This module computes the same interpolant
exactly, with numpy and scipy; its inner loops are compiled by numba (the cavities and stolen
areas in :mod:`tactile_env.sibson_kernel`, the Bowyer-Watson insertion in
:mod:`tactile_env.insertion_kernel`, the near-site lookups in :mod:`tactile_env.site_kernel`):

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

import numpy as np
from scipy.spatial import Delaunay, QhullError

from tactile_env.bounded_cache import BoundedCache
from tactile_env.insertion_kernel import insert_site, insert_sites
from tactile_env.sibson_kernel import circumcentre_offset, points_in_any_circle, sibson_dense, sibson_sparse
from tactile_env.site_kernel import pairs_within, site_under_queries

DUPLICATE_TOLERANCE_M = 1e-9
#: Base states (query buckets, triangulation, values of the base sites alone) by a hash of the
#: query grid and base sites. A process meets one per workspace, since every env and oracle of a
#: workspace pads with the same table prior; 16 (about 0.2 MB each, mostly the 80 x 80 query
#: grid's buckets and sites) leaves room for the few workspaces a process uses (a benchmark one, a test suite
#: a handful), while a stream of ever new workspaces can no longer grow it without bound.
_BASE_STATE_CACHE: BoundedCache[str, tuple] = BoundedCache(16)
#: Triangulations of the base sites of :func:`natural_neighbour` (``base_sites``) by a hash of
#: them: one per workspace's table prior, a few kB each.
_BASE_TRIANGULATION_CACHE: BoundedCache[str, _TriangulationGeometry] = BoundedCache(16)


def natural_neighbour(
    xy: np.ndarray,
    z: np.ndarray,
    query_xy: np.ndarray,
    *,
    duplicate_tolerance_m: float = DUPLICATE_TOLERANCE_M,
    base_sites: int = 0,
) -> np.ndarray:
    """Sibson natural-neighbour interpolation of scattered data.

    Args:
        xy: data sites, shape (n, 2).
        z: data values, shape (n,).
        query_xy: query points, shape (m, 2).
        duplicate_tolerance_m: sites closer than this are merged (z averaged).
        base_sites: where positive, the first ``base_sites`` sites are a base that many calls
            share (the table prior): their triangulation is made once per process and the other
            sites are inserted into it in order by Bowyer-Watson (:func:`tactile_env.insertion_kernel.insert_sites`),
            instead of qhull triangulating all of them; qhull does where an insertion fails its
            checks (a site outside the base's hull, among others). The same Delaunay
            triangulation, with its triangles in another order, so the values differ from
            qhull's by rounding only; fastest where each site lies close to the one before.

    Returns:
        Interpolated values, shape (m,): exact Sibson inside the convex hull of the sites,
        see the module docstring for the hull's outside and for degenerate inputs.

    Raises:
        ValueError: bad shapes or non-finite values; ``base_sites`` not an integer in [0, n].
    """
    xy, z, query_xy = _validated(xy, z, query_xy)
    if isinstance(base_sites, bool) or not isinstance(base_sites, int | np.integer) or not 0 <= base_sites <= len(xy):
        raise ValueError(f"base_sites must be an integer in [0, {len(xy)}] (the sites given), got {base_sites!r}")
    base_xy = xy[:base_sites]
    xy, z = merge_duplicates(xy, z, duplicate_tolerance_m)
    if len(xy) == 1:
        return np.full(len(query_xy), z[0])
    geometry = None
    # The merge keeps each site's first occurrence in order: the base comes through unchanged
    # unless two of its own sites merged.
    if base_sites >= 3 and len(xy) > base_sites and np.array_equal(xy[:base_sites], base_xy):
        geometry = _inserted_into_base(xy, base_sites)
    if geometry is not None:
        hull_edges = geometry.hull_edges()
    else:
        try:
            triangulation = Delaunay(xy)
        except QhullError:
            return _collinear_interpolation(xy, z, query_xy)
        geometry, hull_edges = _TriangulationGeometry.of_delaunay(triangulation), triangulation.convex_hull
    # Queries outside the hull, or on its boundary (where the Voronoi cell of q is unbounded
    # and Sibson's interpolant is the linear one along the hull edge), go to the boundary rule.
    # Only queries near the boundary or outside need it: the others are inside by any measure.
    scale_m = float(np.max(np.abs(xy)))
    near = np.flatnonzero(_inner_distance(xy, hull_edges, query_xy) <= duplicate_tolerance_m + 1e-9 * scale_m)
    inside = np.ones(len(query_xy), dtype=bool)
    values = np.zeros(len(query_xy))
    if len(near):
        boundary_values, boundary_distance = _hull_boundary_interpolation(xy, hull_edges, z, query_xy[near])
        # A query within 1e-9 of the hull is on it for the rule; farther out it is outside.
        inside[near] = (_inner_distance(xy, hull_edges, query_xy[near]) > 0.0) & (
            boundary_distance > duplicate_tolerance_m
        )
        values[near] = np.where(inside[near], 0.0, boundary_values)
    inside_indices = np.flatnonzero(inside)
    if len(inside_indices):
        values[inside_indices] = geometry.interpolate(z, query_xy[inside_indices], duplicate_tolerance_m)
    return values


def _inserted_into_base(xy: np.ndarray, base_sites: int) -> _TriangulationGeometry | None:
    """The Delaunay triangulation of ``xy``: its first ``base_sites`` triangulated by qhull (cached), the rest inserted.

    None where qhull cannot triangulate the base or an insertion fails its checks.
    """
    base_xy = np.ascontiguousarray(xy[:base_sites])
    key = hashlib.sha1(base_xy.tobytes()).hexdigest()
    base = _BASE_TRIANGULATION_CACHE.get(key)
    if base is None:
        try:
            base = _TriangulationGeometry.of_delaunay(Delaunay(base_xy))
        except QhullError:
            return None
        _BASE_TRIANGULATION_CACHE.put(key, base)
    n_base = len(base.simplices)
    capacity = n_base + 2 * (len(xy) - base_sites)
    topology = np.empty((capacity, 6), dtype=np.int64)
    circles = np.empty((capacity, 4))
    topology[:n_base], circles[:n_base] = base._topology, base._circles
    points = np.ascontiguousarray(xy, dtype=float)
    n_triangles = insert_sites(points, base_sites, topology, circles, n_base)
    if n_triangles < 0:
        return None
    return _TriangulationGeometry(points, topology[:n_triangles], circles[:n_triangles])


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
    xy_array = np.ascontiguousarray(xy, dtype=float)
    # A sweep over the sites sorted by x, with the test of cKDTree.query_pairs.
    pairs = pairs_within(xy_array, np.argsort(xy_array[:, 0], kind="stable"), tolerance_m)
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
    The triangulation is updated by Bowyer-Watson insertion of the one site
    (:meth:`_TriangulationGeometry.inserted`); where that cannot be done safely (a site not
    strictly inside the hull, a cavity not star-shaped from the site) qhull rebuilds it.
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
        self._query_buckets = _query_buckets(self.query_xy)
        triangulation = Delaunay(self._xy)
        self._geometry = _TriangulationGeometry.of_delaunay(triangulation)
        _, boundary_distance = _hull_boundary_interpolation(
            triangulation.points, triangulation.convex_hull, self._base_z, self.query_xy
        )
        if np.any(triangulation.find_simplex(self.query_xy) < 0) or np.any(boundary_distance <= DUPLICATE_TOLERANCE_M):
            raise ValueError("every query point must lie strictly inside the convex hull of base_xy")
        on_site, nearest = self._geometry._nearest_site(self.query_xy, DUPLICATE_TOLERANCE_M)
        self._site_of_query = np.where(on_site, nearest, -1)
        self._values = np.zeros(len(self.query_xy))
        self._recompute(np.arange(len(self.query_xy)))
        return self._query_buckets, self._geometry, self._site_of_query, self._values.copy()

    def reset(self) -> None:
        """Forget every added site: back to the base sites only."""
        self._xy = self._base_xy.copy()
        self._z_sum = self._base_z.copy()
        self._count = np.ones(len(self._base_z))
        # The cached geometry and sites of the queries are shared by every instance of this base;
        # they are never written to, since an insertion builds new arrays
        # (:meth:`_TriangulationGeometry.inserted`, :meth:`_with_site_of_queries`).
        self._query_buckets, self._geometry, self._site_of_query, base_values = self._base_state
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
            incident = np.any(self._geometry.simplices == nearest, axis=1)
            affected = self._queries_in_circles(self._geometry.centres[incident], self._geometry.radii[incident])
            self._recompute(affected)
            return affected
        old = self._geometry
        self._xy = np.vstack([self._xy, xy])
        self._z_sum = np.append(self._z_sum, z)
        self._count = np.append(self._count, 1.0)
        insertion = self._inserted(old)
        if insertion is None:
            insertion = self._rebuilt(old)
        self._geometry, destroyed, created = insertion
        self._site_of_query = self._with_site_of_queries(len(self._xy) - 1)
        centres = np.vstack([old.centres[destroyed], self._geometry.centres[created]])
        radii = np.concatenate([old.radii[destroyed], self._geometry.radii[created]])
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
        # add replaces the geometry and the site arrays rather than writing into them, apart
        # from a duplicate's sum and count, hence their copies.
        saved = (self._xy, self._z_sum.copy(), self._count.copy(), self._geometry, self._site_of_query)
        saved_values = self._values.copy()
        try:
            self.add(xy, z)
            return self._values
        finally:
            self._xy, self._z_sum, self._count, self._geometry, self._site_of_query = saved
            self._values = saved_values

    def _with_site_of_queries(self, site: int) -> np.ndarray:
        """The site each query lies on (-1: none) once ``site`` is added: a new array where it takes a query.

        The rule of :meth:`_TriangulationGeometry._nearest_site`: a query takes the nearest site
        within the tolerance, of equally near ones the lowest index, so a later site takes a
        query only where it is strictly nearer.
        """
        site_xy = self._xy[site]
        # Twice the tolerance, far above rounding, gathers every candidate; the test itself follows.
        near = self._queries_in_circles(site_xy[None, :], np.array([2.0 * DUPLICATE_TOLERANCE_M]))
        if len(near) == 0:
            return self._site_of_query
        site_of_query = self._site_of_query.copy()
        for query in near.tolist():
            dx, dy = site_xy - self.query_xy[query]
            squared = dx * dx + dy * dy
            previous = site_of_query[query]
            if np.sqrt(squared) <= DUPLICATE_TOLERANCE_M and (
                previous < 0 or squared < _squared_distance(self._xy[previous], self.query_xy[query])
            ):
                site_of_query[query] = site
        return site_of_query

    def _inserted(self, old: _TriangulationGeometry) -> tuple[_TriangulationGeometry, np.ndarray, np.ndarray] | None:
        """The Bowyer-Watson insertion of the last site into ``old``; None where it cannot be trusted."""
        return old.inserted(self._xy)

    def _rebuilt(self, old: _TriangulationGeometry) -> tuple[_TriangulationGeometry, np.ndarray, np.ndarray]:
        """The triangulation of all sites by qhull, and the triangles destroyed and created, told by their keys."""
        new = _TriangulationGeometry.of_delaunay(Delaunay(self._xy))
        old_keys, new_keys = old.keys(), new.keys()
        destroyed = np.flatnonzero(~_contained(old_keys, new_keys))
        created = np.flatnonzero(~_contained(new_keys, old_keys))
        return new, destroyed, created

    def _queries_in_circles(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """The queries, increasing, in at least one of the circles (c, 2), (c,) [m], widened by a rounding margin."""
        if len(centres) == 0:
            return np.zeros(0, dtype=np.int64)
        buckets = self._query_buckets
        return points_in_any_circle(
            self.query_xy,
            buckets.order,
            buckets.starts,
            buckets.low,
            buckets.cell,
            buckets.shape,
            np.ascontiguousarray(centres),
            radii * (1.0 + 1e-9) + 1e-12,
        )

    def _recompute(self, affected: np.ndarray) -> None:
        if len(affected):
            z = self._z_sum / self._count
            self._values[affected] = self._geometry.interpolate(
                z, self.query_xy[affected], DUPLICATE_TOLERANCE_M, self._site_of_query[affected]
            )


def _query_buckets(query_xy: np.ndarray) -> _Buckets:
    """The fixed queries in buckets about two query spacings wide, for the queries in a few circles."""
    extent = np.maximum(query_xy.max(axis=0) - query_xy.min(axis=0), 1e-300)
    return _Buckets(query_xy, 2.0 * float(np.sqrt(extent[0] * extent[1] / len(query_xy))))


def _squared_distance(a: np.ndarray, b: np.ndarray) -> float:
    """dx^2 + dy^2 between two points (2,), as :meth:`_TriangulationGeometry._nearest_site` computes it."""
    dx, dy = a - b
    return float(dx * dx + dy * dy)


def _contained(keys: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Whether each of ``keys`` is one of ``other`` (both 1-d integer arrays)."""
    ordered = np.sort(other)
    position = np.minimum(np.searchsorted(ordered, keys), len(ordered) - 1)
    return ordered[position] == keys


class _TriangulationGeometry:
    """Counter-clockwise simplices, neighbours and circumcircles of a Delaunay triangulation.

    Never written to once built: an insertion makes a new one, so one geometry can be shared
    (the cached base state) and kept (to undo an insertion).

    Args:
        points: the sites (n, 2) [m].
        topology: per triangle (t, 6), its vertices counter-clockwise, then the triangle across the
            edge opposite each vertex (-1 on the hull).
        circles: per triangle (t, 4), its circumcentre (x, y) [m], circumradius r [m] and the
            centre's power x^2 + y^2 - r^2 [m^2].

    Attributes:
        points: as given.
        simplices: the vertices (t, 3), a view of ``topology``.
        neighbours: the neighbours (t, 3), a view of ``topology``.
        centres: the circumcentres (t, 2) [m], a view of ``circles``.
        radii: the circumradii (t,) [m], a view of ``circles``.
    """

    def __init__(self, points: np.ndarray, topology: np.ndarray, circles: np.ndarray) -> None:
        # One array for the integers and one for the floats, so that an insertion copies two.
        self.points = points
        self._topology = topology
        self._circles = circles
        self.simplices = topology[:, :3]
        self.neighbours = topology[:, 3:]
        self.centres = circles[:, :2]
        self.radii = circles[:, 2]
        self._centre_power = circles[:, 3]

    @classmethod
    def of_delaunay(cls, triangulation: Delaunay) -> _TriangulationGeometry:
        """The geometry of a qhull triangulation, its triangles turned counter-clockwise."""
        points = triangulation.points
        simplices = triangulation.simplices.astype(np.int64)
        neighbours = triangulation.neighbors.astype(np.int64)
        a, b, c = (points[simplices[:, k]] for k in range(3))
        clockwise = _cross(b - a, c - a) < 0
        # Swap vertices 1 and 2 (and the neighbours opposite them) to make every triangle CCW.
        simplices[clockwise, 1], simplices[clockwise, 2] = simplices[clockwise, 2], simplices[clockwise, 1].copy()
        neighbours[clockwise, 1], neighbours[clockwise, 2] = neighbours[clockwise, 2], neighbours[clockwise, 1].copy()
        return cls(points, np.hstack([simplices, neighbours]), _circumcircles(points, simplices))

    def keys(self) -> np.ndarray:
        """One integer per triangle (t,) that names its vertex set, whatever their order."""
        simplices = self.simplices
        smallest, largest = simplices.min(axis=1), simplices.max(axis=1)
        middle = simplices.sum(axis=1) - smallest - largest
        # Site indices only grow, so a fixed base keeps keys comparable across insertions.
        base = np.int64(1 << 20)
        return (smallest * base + middle) * base + largest

    def hull_edges(self) -> np.ndarray:
        """The hull's edges (k, 2), site indices: the triangles' edges with no triangle across them."""
        triangle, opposite = np.nonzero(self.neighbours < 0)
        return np.column_stack(
            [self.simplices[triangle, (opposite + 1) % 3], self.simplices[triangle, (opposite + 2) % 3]]
        )

    def inserted(self, points: np.ndarray) -> tuple[_TriangulationGeometry, np.ndarray, np.ndarray] | None:
        """Bowyer-Watson insertion of the last of ``points`` (the others being this geometry's sites).

        The cavity is the connected set of triangles whose circumcircle strictly contains the new
        site p, grown from the triangle that holds p; it is replaced by the fan of its boundary
        edges to p (Bowyer 1981, Watson 1981). Every step is checked: p must lie in a triangle
        (so inside the hull), the cavity's boundary must be one simple cycle with two edges more
        than the cavity has triangles (a disc with no vertex inside, which would be lost), every
        fan triangle must be counter-clockwise by a margin (the cavity star-shaped from p, which
        also keeps p off the hull), and the triangles outside must face the cavity across its
        edges. Where a check fails the caller rebuilds with qhull. The loop is compiled
        (:func:`tactile_env.insertion_kernel.insert_site`).

        Args:
            points: the sites (n + 1, 2) [m], this geometry's n and then the new one.

        Returns:
            The new geometry, the indices of the triangles destroyed (in this geometry) and of
            those created (in the new one, the destroyed slots first); None where a check failed.
        """
        found, topology, circles, destroyed, created = insert_site(points, self._topology, self._circles)
        if not found:
            return None
        return _TriangulationGeometry(points, topology, circles), destroyed, created

    def _nearest_site(self, query_xy: np.ndarray, tolerance_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Whether each query lies within ``tolerance_m`` of a site, and that site's index, per query.

        The distance is ``cKDTree.query``'s, ``sqrt(dx^2 + dy^2)``.
        """
        low, high = query_xy.min(axis=0) - 2.0 * tolerance_m, query_xy.max(axis=0) + 2.0 * tolerance_m
        candidates = np.flatnonzero(np.all((self.points >= low) & (self.points <= high), axis=1))
        if len(query_xy) * len(candidates) > 200_000:
            # A sweep over the sites sorted by x; it leaves exact ties to the buckets below.
            order = np.argsort(self.points[:, 0], kind="stable")
            sites = np.ascontiguousarray(self.points, dtype=float)
            unique, on_site, nearest = site_under_queries(
                sites, order, np.ascontiguousarray(sites[order, 0]), np.ascontiguousarray(query_xy), tolerance_m
            )
            if unique:
                return on_site, nearest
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

    def interpolate(
        self,
        z: np.ndarray,
        query_xy: np.ndarray,
        duplicate_tolerance_m: float,
        site_of_query: np.ndarray | None = None,
    ) -> np.ndarray:
        """Exact Sibson values at queries strictly inside the hull.

        Each query's cavity is the set of triangles whose circumcircle holds it, and the stolen
        areas are summed over its (query, triangle) pairs (module docstring); the loops are
        compiled (:mod:`tactile_env.sibson_kernel`).

        Args:
            z: the values at the sites, (n_sites,).
            query_xy: the queries (k, 2) [m].
            duplicate_tolerance_m: a query this close to a site takes its value [m].
            site_of_query: where the caller keeps it, the site each query lies on by that rule
                (:meth:`_nearest_site`), -1 for none, (k,); None: searched here.

        Returns:
            The values, (k,).
        """
        values = np.empty(len(query_xy))
        if site_of_query is None:
            on_site, nearest = self._nearest_site(query_xy, duplicate_tolerance_m)
        else:
            on_site, nearest = site_of_query >= 0, site_of_query
        values[on_site] = z[nearest[on_site]]
        off_site = np.flatnonzero(~on_site)
        if len(off_site) == 0:
            return values
        queries = np.ascontiguousarray(query_xy[off_site])
        z = np.ascontiguousarray(z, dtype=float)
        if len(queries) * len(self.simplices) <= 4_000_000:
            # Few enough pairs to test every query against every circle near them.
            values[off_site] = sibson_dense(queries, self.points, self._topology, self._circles, z)
            return values
        # Many queries and triangles (a whole grid from scratch): each circle meets the queries
        # of the buckets it overlaps, about one median radius wide.
        buckets = _Buckets(queries, float(np.median(self.radii)))
        values[off_site] = sibson_sparse(
            queries,
            buckets.order,
            buckets.starts,
            buckets.low,
            buckets.cell,
            buckets.shape,
            self.points,
            self._topology,
            self._circles,
            z,
        )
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


def _circumcircles(points: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    """Circumcentre (x, y) [m], circumradius [m] and the centre's power x^2 + y^2 - r^2 [m^2] of triangles, (t, 4).

    Computed from the vertex of the largest angle (opposite the longest edge; of the tied ones the
    lowest site index), whatever the order of the vertices: the cross product then has its smallest
    relative error (about 1e-16 / sin of that angle; from the vertex of a needle's sharp angle it
    is 1e-16 times the needle's aspect ratio), and a triangle's circle does not hang on how qhull
    or an insertion ordered it.

    Args:
        points: the sites (n, 2) [m].
        simplices: the triangles' vertices (t, 3), counter-clockwise.
    """
    corners = points[simplices]
    opposite = corners[:, [2, 0, 1]] - corners[:, [1, 2, 0]]
    length2 = opposite[..., 0] * opposite[..., 0] + opposite[..., 1] * opposite[..., 1]
    longest = length2 == length2.max(axis=1, keepdims=True)
    origin = np.where(longest, simplices, np.iinfo(np.int64).max).argmin(axis=1)
    rows = np.arange(len(simplices))
    (ox, oy), (ux, uy), (vx, vy) = (corners[rows, (origin + k) % 3].T for k in range(3))
    offset_x, offset_y = circumcentre_offset(ox, oy, ux, uy, vx, vy)
    centre_x, centre_y = ox + offset_x, oy + offset_y
    radii = np.sqrt(offset_x * offset_x + offset_y * offset_y)
    return np.column_stack([centre_x, centre_y, radii, centre_x * centre_x + centre_y * centre_y - radii * radii])


def _inner_distance(points: np.ndarray, hull_edges: np.ndarray, query_xy: np.ndarray) -> np.ndarray:
    """Signed distance (m,) of queries to the hull's boundary lines: positive inside, negative outside.

    Inside a convex hull, the distance to its boundary is the smallest distance to its edges' lines.

    Args:
        points: the sites (n, 2) [m].
        hull_edges: the hull's edges (k, 2), site indices.
        query_xy: the queries (m, 2) [m].
    """
    start, end = points[hull_edges[:, 0]], points[hull_edges[:, 1]]
    normal = np.column_stack([start[:, 1] - end[:, 1], end[:, 0] - start[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    centre = points.mean(axis=0)
    normal *= np.where(((centre - start) * normal).sum(axis=1) < 0.0, -1.0, 1.0)[:, None]
    offset = (start * normal).sum(axis=1)
    # One row per edge, so that the minimum runs over rows.
    distance = normal[:, :1] * query_xy[:, 0] + normal[:, 1:] * query_xy[:, 1] - offset[:, None]
    return distance.min(axis=0)


def _hull_boundary_interpolation(
    points: np.ndarray, edges: np.ndarray, z: np.ndarray, query_xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation at the nearest point of the hull boundary, and the distance to it, each (m,).

    Args:
        points: the sites (n, 2) [m].
        edges: the hull's edges (k, 2), site indices.
        z: the sites' values (n,).
        query_xy: the queries (m, 2) [m].
    """
    start, end = points[edges[:, 0]], points[edges[:, 1]]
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
