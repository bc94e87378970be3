"""The Bowyer-Watson insertion of one site into a Delaunay triangulation, compiled by numba.

:meth:`tactile_env.reconstruction._TriangulationGeometry.inserted` states the method and its
checks; this module holds its loop. Walked in plain Python it cost about 0.2 ms an insertion at
150 contacts, a tenth of an env step; compiled, a few microseconds. The arithmetic (the in-circle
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
    # The in-circle test of the Sibson loops, so that the cavity is the one a query there sees.
    squared = px * px + py * py
    candidate = np.zeros(n_triangles, dtype=np.bool_)
    start = -1
    for triangle in range(n_triangles):
        power = squared - 2.0 * (px * circles[triangle, 0] + py * circles[triangle, 1]) + circles[triangle, 3]
        if power < 0.0:
            candidate[triangle] = True
            if start < 0:
                # The triangle that holds p (on an edge counts) is a candidate: its circle holds all of it.
                ax, ay = points[topology[triangle, 0], 0], points[topology[triangle, 0], 1]
                bx, by = points[topology[triangle, 1], 0], points[topology[triangle, 1], 1]
                cx, cy = points[topology[triangle, 2], 0], points[topology[triangle, 2], 1]
                if (
                    (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0.0
                    and (cx - bx) * (py - by) - (cy - by) * (px - bx) >= 0.0
                    and (ax - cx) * (py - cy) - (ay - cy) * (px - cx) >= 0.0
                ):
                    start = triangle
    if start < 0:
        return failed
    # The cavity: the candidates connected to the start through shared edges.
    in_cavity = np.zeros(n_triangles, dtype=np.bool_)
    cavity = np.empty(n_triangles, dtype=np.int64)
    in_cavity[start] = True
    cavity[0] = start
    size, head = 1, 0
    while head < size:
        triangle = cavity[head]
        head += 1
        for k in range(3):
            neighbour = topology[triangle, 3 + k]
            if neighbour >= 0 and candidate[neighbour] and not in_cavity[neighbour]:
                in_cavity[neighbour] = True
                cavity[size] = neighbour
                size += 1
    # Its boundary edges a -> b, counter-clockwise around it: b, the triangle outside (-1: the
    # hull) and the cavity triangle inside, by edge.
    edge_a = np.empty(3 * size, dtype=np.int64)
    edge_b = np.empty(3 * size, dtype=np.int64)
    edge_outside = np.empty(3 * size, dtype=np.int64)
    edge_inside = np.empty(3 * size, dtype=np.int64)
    n_edges = 0
    for i in range(size):
        triangle = cavity[i]
        for k in range(3):
            neighbour = topology[triangle, 3 + k]
            if neighbour < 0 or not in_cavity[neighbour]:
                edge_a[n_edges] = topology[triangle, (k + 1) % 3]
                edge_b[n_edges] = topology[triangle, (k + 2) % 3]
                edge_outside[n_edges] = neighbour
                edge_inside[n_edges] = triangle
                n_edges += 1
    # A disc with no vertex inside: two edges more than triangles, each vertex starting one edge.
    if n_edges != size + 2:
        return failed
    for i in range(n_edges):
        for j in range(i):
            if edge_a[i] == edge_a[j]:
                return failed
    # The edges in cycle order, from the lowest vertex (a start that hangs on no visiting order).
    first = 0
    for i in range(1, n_edges):
        if edge_a[i] < edge_a[first]:
            first = i
    cycle = np.empty(n_edges, dtype=np.int64)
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
            return failed
        cycle[length] = found
        length += 1
    if length != n_edges:
        return failed
    destroyed = np.sort(cavity[:size])
    created = np.empty(n_edges, dtype=np.int64)
    created[:size] = destroyed
    created[size] = n_triangles
    created[size + 1] = n_triangles + 1
    new_topology = np.empty((n_triangles + 2, 6), dtype=np.int64)
    new_topology[:n_triangles] = topology
    new_circles = np.empty((n_triangles + 2, 4))
    new_circles[:n_triangles] = circles
    for i in range(n_edges):
        edge = cycle[i]
        a, b, outside = edge_a[edge], edge_b[edge], edge_outside[edge]
        ax, ay = points[a, 0], points[a, 1]
        bx, by = points[b, 0], points[b, 1]
        abx, aby, apx, apy, bpx, bpy = bx - ax, by - ay, px - ax, py - ay, px - bx, py - by
        orientation = abx * apy - aby * apx
        ab2, ap2, bp2 = abx * abx + aby * aby, apx * apx + apy * apy, bpx * bpx + bpy * bpy
        if not orientation > FAN_ORIENTATION_EPSILON * math.sqrt(ab2 * max(ap2, bp2)):
            return failed
        # Fan triangle i is (a, b, p): across b p lies fan triangle i + 1, across p a fan
        # triangle i - 1, across a b the triangle outside.
        slot = created[i]
        new_topology[slot, 0], new_topology[slot, 1], new_topology[slot, 2] = a, b, site
        new_topology[slot, 3] = created[(i + 1) % n_edges]
        new_topology[slot, 4] = created[(i - 1) % n_edges]
        new_topology[slot, 5] = outside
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
            return failed
        new_circles[slot, 0], new_circles[slot, 1], new_circles[slot, 2] = centre_x, centre_y, radius
        new_circles[slot, 3] = centre_x * centre_x + centre_y * centre_y - radius * radius
    # The triangles outside face the fan across the cavity's edges; checked against the old
    # topology (the fan rows may already stand in destroyed slots).
    for i in range(n_edges):
        edge = cycle[i]
        outside, inside = edge_outside[edge], edge_inside[edge]
        if outside >= 0:
            matches, column = 0, -1
            for k in range(3):
                if topology[outside, 3 + k] == inside:
                    matches += 1
                    if column < 0:
                        column = 3 + k
            if matches != 1:
                return failed
            new_topology[outside, column] = created[i]
    return True, new_topology, new_circles, destroyed, created
