"""The Bowyer-Watson insertion of sites into a Delaunay triangulation, compiled by numba.

:meth:`tactile_env.reconstruction._TriangulationGeometry.inserted` states the method and its
checks; this module holds its loop, for one site (:func:`insert_site`, an episode's contact) and
for many in a row (:func:`insert_sites`, a whole scan into the table prior's triangulation).
Walked in plain Python it cost about 0.2 ms an insertion at 150 contacts, a tenth of an env step;
compiled, a few microseconds. The arithmetic (the in-circle
test, the orientations, each new circle from the vertex :func:`_circumcircles` would choose) is
written as the Python version wrote it, so the triangles and circles are the same bit for bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from tactile_env.sibson_kernel import compiled_circumcentre_offset

#: A fan triangle (a, b, p) is trusted only where its orientation cross(b - a, p - a) exceeds this
#: fraction of |b - a| * max(|p - a|, |p - b|) (the sine of its angle, roughly): far above the
#: rounding of the cross product (about 1e-16 of that), so a positive sign is the true one, and
#: far below any triangle a real contact makes.
FAN_ORIENTATION_EPSILON = 1e-10


@numba.njit(cache=True, error_model="numpy", inline="always")
def _power(px: float, py: float, circles: np.ndarray, triangle: int) -> float:
    """|p - c|^2 - r^2 of p and a triangle's circle: negative strictly inside it (the Sibson loops' in-circle test)."""
    return (px * px + py * py) - 2.0 * (px * circles[triangle, 0] + py * circles[triangle, 1]) + circles[triangle, 3]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _holds(points: np.ndarray, topology: np.ndarray, triangle: int, px: float, py: float) -> bool:
    """Whether the triangle holds p (on an edge counts)."""
    ax, ay = points[topology[triangle, 0], 0], points[topology[triangle, 0], 1]
    bx, by = points[topology[triangle, 1], 0], points[topology[triangle, 1], 1]
    cx, cy = points[topology[triangle, 2], 0], points[topology[triangle, 2], 1]
    return (
        (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0.0
        and (cx - bx) * (py - by) - (cy - by) * (px - bx) >= 0.0
        and (ax - cx) * (py - cy) - (ay - cy) * (px - cx) >= 0.0
    )


@numba.njit(cache=True, error_model="numpy")
def _insert_in_place(
    points: np.ndarray,
    site: int,
    start: int,
    topology: np.ndarray,
    circles: np.ndarray,
    n_triangles: int,
    stamp: np.ndarray,
    cavity: np.ndarray,
    created: np.ndarray,
    scratch: np.ndarray,
) -> int:
    """Bowyer-Watson insertion of ``points[site]`` into the first ``n_triangles`` rows, in place.

    Args:
        points: the sites (n, 2) [m].
        site: the row of the new site p.
        start: a triangle that holds p and whose circle holds it strictly.
        topology: (capacity, 6) per triangle its vertices counter-clockwise, then the triangle
            across the edge opposite each vertex (-1 on the hull); rows from ``n_triangles`` on free.
        circles: (capacity, 4) per triangle its circumcentre x, y [m], radius [m] and the centre's
            power [m^2].
        n_triangles: the triangles in use; the capacity must hold two more.
        stamp: (capacity,) scratch, never holding 2 * site + 1 or 2 * site + 2 on entry.
        cavity: (capacity,) scratch.
        scratch: (6, capacity + 2) scratch: the cavity's boundary edges, their cycle, their columns.
        created: (capacity + 2,) on return its first size rows are the triangles destroyed
            (increasing), then the two new rows; the fan's triangles stand in all of them.

    Returns:
        The cavity's size; 0 where a check failed (the rows may then be partly written).
    """
    px, py = points[site, 0], points[site, 1]
    # The cavity: the triangles whose circle holds p strictly, connected to the start.
    in_cavity, tested = 2 * site + 1, 2 * site + 2
    stamp[start] = in_cavity
    cavity[0] = start
    size, head = 1, 0
    while head < size:
        triangle = cavity[head]
        head += 1
        for k in range(3):
            neighbour = topology[triangle, 3 + k]
            if neighbour >= 0 and stamp[neighbour] != in_cavity and stamp[neighbour] != tested:
                if _power(px, py, circles, neighbour) < 0.0:
                    stamp[neighbour] = in_cavity
                    cavity[size] = neighbour
                    size += 1
                else:
                    stamp[neighbour] = tested
    # Its boundary edges a -> b, counter-clockwise around it: b, the triangle outside (-1: the
    # hull) and the cavity triangle inside, by edge.
    # (A connected set of triangles has at most two boundary edges more than triangles.)
    edge_a, edge_b, edge_outside, edge_inside, cycle, column = (
        scratch[0],
        scratch[1],
        scratch[2],
        scratch[3],
        scratch[4],
        scratch[5],
    )
    n_edges = 0
    for i in range(size):
        triangle = cavity[i]
        for k in range(3):
            neighbour = topology[triangle, 3 + k]
            if neighbour < 0 or stamp[neighbour] != in_cavity:
                edge_a[n_edges] = topology[triangle, (k + 1) % 3]
                edge_b[n_edges] = topology[triangle, (k + 2) % 3]
                edge_outside[n_edges] = neighbour
                edge_inside[n_edges] = triangle
                n_edges += 1
    # A disc with no vertex inside: two edges more than triangles, each vertex starting one edge.
    if n_edges != size + 2:
        return 0
    for i in range(n_edges):
        for j in range(i):
            if edge_a[i] == edge_a[j]:
                return 0
    # The edges in cycle order, from the lowest vertex (a start that hangs on no visiting order).
    first = 0
    for i in range(1, n_edges):
        if edge_a[i] < edge_a[first]:
            first = i
    cycle[0] = first
    length = 1
    while length <= n_edges:
        following = edge_b[cycle[length - 1]]
        if following == edge_a[first]:
            break
        found = -1
        for i in range(n_edges):
            if edge_a[i] == following:
                found = i
        if found < 0 or length == n_edges:
            return 0
        cycle[length] = found
        length += 1
    if length != n_edges:
        return 0
    # The destroyed triangles, increasing (an insertion sort: cavities hold a few triangles).
    for i in range(size):
        triangle = cavity[i]
        j = i
        while j > 0 and created[j - 1] > triangle:
            created[j] = created[j - 1]
            j -= 1
        created[j] = triangle
    created[size] = n_triangles
    created[size + 1] = n_triangles + 1
    # The triangles outside face the fan across the cavity's edges: checked before any row is
    # written (no outside triangle is in the cavity, so their rows are still the old ones).
    for i in range(n_edges):
        edge = cycle[i]
        outside, inside = edge_outside[edge], edge_inside[edge]
        column[i] = -1
        if outside >= 0:
            matches = 0
            for k in range(3):
                if topology[outside, 3 + k] == inside:
                    matches += 1
                    if column[i] < 0:
                        column[i] = 3 + k
            if matches != 1:
                return 0
    for i in range(n_edges):
        edge = cycle[i]
        a, b, outside = edge_a[edge], edge_b[edge], edge_outside[edge]
        ax, ay = points[a, 0], points[a, 1]
        bx, by = points[b, 0], points[b, 1]
        abx, aby, apx, apy, bpx, bpy = bx - ax, by - ay, px - ax, py - ay, px - bx, py - by
        orientation = abx * apy - aby * apx
        ab2, ap2, bp2 = abx * abx + aby * aby, apx * apx + apy * apy, bpx * bpx + bpy * bpy
        if not orientation > FAN_ORIENTATION_EPSILON * math.sqrt(ab2 * max(ap2, bp2)):
            return 0
        # Fan triangle i is (a, b, p): across b p lies fan triangle i + 1, across p a fan
        # triangle i - 1, across a b the triangle outside.
        slot = created[i]
        topology[slot, 0], topology[slot, 1], topology[slot, 2] = a, b, site
        topology[slot, 3] = created[(i + 1) % n_edges]
        topology[slot, 4] = created[(i - 1) % n_edges]
        topology[slot, 5] = outside
        # The circle from the vertex of the largest angle, opposite the longest edge (of equal
        # ones the lowest site index), as _circumcircles computes it.
        origin = 0
        if (ap2 > bp2) or (ap2 == bp2 and b < a):
            origin = 1
        longest, longest_vertex = (ap2, b) if origin == 1 else (bp2, a)
        if (ab2 > longest) or (ab2 == longest and site < longest_vertex):
            origin = 2
        if origin == 0:
            ox, oy, ux, uy, vx, vy = ax, ay, bx, by, px, py
        elif origin == 1:
            ox, oy, ux, uy, vx, vy = bx, by, px, py, ax, ay
        else:
            ox, oy, ux, uy, vx, vy = px, py, ax, ay, bx, by
        offset_x, offset_y = compiled_circumcentre_offset(ox, oy, ux, uy, vx, vy)
        centre_x, centre_y = ox + offset_x, oy + offset_y
        radius = math.sqrt(offset_x * offset_x + offset_y * offset_y)
        if not (np.isfinite(centre_x) and np.isfinite(centre_y) and np.isfinite(radius)):
            return 0
        circles[slot, 0], circles[slot, 1], circles[slot, 2] = centre_x, centre_y, radius
        circles[slot, 3] = centre_x * centre_x + centre_y * centre_y - radius * radius
        if outside >= 0:
            topology[outside, column[i]] = slot
    return size


@numba.njit(cache=True, error_model="numpy")
def insert_site(
    points: np.ndarray, topology: np.ndarray, circles: np.ndarray
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bowyer-Watson insertion of the last of ``points`` into the triangulation of the others.

    Args:
        points: the sites (n + 1, 2) [m]: the triangulation's n, then the new one p.
        topology: per triangle (t, 6), its vertices counter-clockwise, then the triangle across
            the edge opposite each vertex (-1 on the hull).
        circles: per triangle (t, 4), circumcentre x, y [m], radius [m] and the centre's power [m^2].

    Returns:
        Whether every check passed; then the new topology (t + 2, 6) and circles (t + 2, 4), the
        triangles destroyed (increasing, indices of the old triangulation) and those created (the
        destroyed slots, then t and t + 1). Where a check failed the arrays are empty.
    """
    failed = (False, np.zeros((0, 6), dtype=np.int64), np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0, np.int64))
    n_triangles = len(topology)
    site = len(points) - 1
    px, py = points[site, 0], points[site, 1]
    # The first triangle that holds p (on an edge counts) and whose circle holds it strictly.
    start = -1
    for triangle in range(n_triangles):
        if _power(px, py, circles, triangle) < 0.0 and _holds(points, topology, triangle, px, py):
            start = triangle
            break
    if start < 0:
        return failed
    new_topology = np.empty((n_triangles + 2, 6), dtype=np.int64)
    new_topology[:n_triangles] = topology
    new_circles = np.empty((n_triangles + 2, 4))
    new_circles[:n_triangles] = circles
    created = np.empty(n_triangles + 2, dtype=np.int64)
    size = _insert_in_place(
        points,
        site,
        start,
        new_topology,
        new_circles,
        n_triangles,
        np.zeros(n_triangles + 2, dtype=np.int64),
        np.empty(n_triangles, dtype=np.int64),
        created,
        np.empty((6, n_triangles + 2), dtype=np.int64),
    )
    if size == 0:
        return failed
    return True, new_topology, new_circles, created[:size].copy(), created[: size + 2].copy()


@numba.njit(cache=True, error_model="numpy")
def insert_sites(
    points: np.ndarray, first_site: int, topology: np.ndarray, circles: np.ndarray, n_triangles: int
) -> int:
    """Bowyer-Watson insertion of ``points[first_site:]``, one after the other in order, in place.

    Each site is found by a walk from a triangle of the site before (towards p across any edge
    that p lies beyond): a site that follows its predecessor closely, as a scan's contacts do,
    is found in a few steps, where :func:`insert_site` tests every triangle.

    Args:
        points: the sites (n, 2) [m]: the triangulation's first ``first_site``, then the new ones.
        first_site: the first site to insert.
        topology: (capacity, 6) as :func:`insert_site` takes it, its first ``n_triangles`` rows
            the triangulation of ``points[:first_site]``; the capacity must hold two more rows
            per site inserted. Written in place.
        circles: (capacity, 4) the triangles' circles, likewise.
        n_triangles: the triangles in use.

    Returns:
        The triangles in use at the end (two more per site); -1 where a site lies outside the
        triangulation or a check failed (the arrays are then partly written and must be dropped).
    """
    capacity = len(topology)
    stamp = np.zeros(capacity, dtype=np.int64)
    cavity = np.empty(capacity, dtype=np.int64)
    created = np.empty(capacity + 2, dtype=np.int64)
    scratch = np.empty((6, capacity + 2), dtype=np.int64)
    triangle = 0
    for site in range(first_site, len(points)):
        if n_triangles + 2 > capacity:
            return -1
        px, py = points[site, 0], points[site, 1]
        steps = 0
        while True:
            beyond = -1
            for k in range(3):
                # The edge opposite vertex k, as _holds tests it.
                a, b = topology[triangle, (k + 1) % 3], topology[triangle, (k + 2) % 3]
                ax, ay, bx, by = points[a, 0], points[a, 1], points[b, 0], points[b, 1]
                if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < 0.0:
                    beyond = k
                    break
            if beyond < 0:
                break
            triangle = topology[triangle, 3 + beyond]
            steps += 1
            if triangle < 0 or steps > n_triangles:
                return -1  # outside the hull, or a walk that does not end
        if not _power(px, py, circles, triangle) < 0.0:
            return -1  # (p on an edge of this triangle lies strictly inside its circle, but for rounding)
        size = _insert_in_place(points, site, triangle, topology, circles, n_triangles, stamp, cavity, created, scratch)
        if size == 0:
            return -1
        n_triangles += 2
        triangle = created[size + 1]  # a triangle at p, where the next site's walk starts
    return n_triangles
