"""The compiled loops of the vertical tap's first touch: every (feature, node) pair, in order.

:mod:`tactile_env.vertical_tap` states the method (the face, vertex and edge terms of the first
touch); this module holds the loops over the nodes of a regular grid that each mesh face, vertex
and edge can reach. With them written as numpy arrays of (feature, node) pairs (about 22,000
vertex pairs a procedural shape, most built only to be dropped), a scan's contacts took 8.6 ms by
the median over the shapes below (both spacings and contact reports, the press included); walked
here, with the vertex pairs that cannot win skipped, 3.6 to 4.5 ms.

Each pair is offered to its node in the order the vectorised version listed them (faces, then
vertices, then edges; features in order, the nodes of each feature's box x-major) and replaces
the node's best where its value is at least as large, so the last of the pairs of the largest
value wins, as there. The arithmetic is the vectorised version's, scalar by scalar, with numba's
defaults (no fast-math: no reassociation or fused multiply-adds), except that the pad's sector
at a point is the one of the largest side value instead of the one its arctangent falls in:
they differ only on a spoke, where both sectors' values agree to rounding. Compared with the
vectorised version on the six built-ins, 30 procedural shapes and 10 of the test family at the
2.5 and 5 mm spacings, the touches and contacts agree within 7e-18 m and the kinds exactly.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Kinds of the feature pair that touches first (as :mod:`tactile_env.vertical_tap` names them).
TABLE, FACE, VERTEX, EDGE = 0, 1, 2, 3
#: The slack of a node's grid index at a box's border, in spacings (the vectorised version's).
_BOX_SLACK = 1e-9


@numba.njit(cache=True, error_model="numpy", inline="always")
def _index_range(low: float, high: float, origin: float, spacing: float, n: int) -> tuple[int, int]:
    """The first and last grid index (clipped to 0 .. n - 1) of the nodes in [low, high] along one axis."""
    first = math.ceil((low - origin) / spacing - _BOX_SLACK)
    last = math.floor((high - origin) / spacing + _BOX_SLACK)
    return max(first, 0), min(last, n - 1)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _sector(w_x: float, w_y: float, sector_normals: np.ndarray) -> int:
    """The sector whose side is the farthest out along w: argmax_k w . m_k (the lowest k of ties).

    It is the sector holding w (:meth:`tactile_env.vertical_tap.PadSurface.sector`) but where w
    lies on a spoke, there the two sectors' values differ by rounding only; a maximum of 16
    products costs a fraction of an arctangent.
    """
    sector = 0
    largest = w_x * sector_normals[0, 0] + w_y * sector_normals[0, 1]
    for k in range(1, len(sector_normals)):
        value = w_x * sector_normals[k, 0] + w_y * sector_normals[k, 1]
        if value > largest:
            sector, largest = k, value
    return sector


@numba.njit(cache=True, error_model="numpy", inline="always")
def _gauge(w_x: float, w_y: float, sector_normals: np.ndarray) -> float:
    """The polygonal radius s(w) = max_k w . m_k / cos(pi / segments) (``PadSurface.gauge``)."""
    sector = _sector(w_x, w_y, sector_normals)
    return w_x * sector_normals[sector, 0] + w_y * sector_normals[sector, 1]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _phi(s: float, knots: np.ndarray) -> float:
    """The piecewise-linear interpolation of s^2 at the ring radii (``PadSurface.phi``)."""
    rings = len(knots) - 1
    band_float = float(math.floor(s * rings))
    band_float = min(max(band_float, 0.0), float(rings - 1))
    band = int(band_float)
    r0, r1 = knots[band], knots[band + 1]
    return (r0 + r1) * s - r0 * r1


@numba.njit(cache=True, error_model="numpy", inline="always")
def _clip_unit(x: float) -> float:
    """x clipped to [0, 1] (NaN stays NaN, as np.clip keeps it)."""
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@numba.njit(cache=True, error_model="numpy", inline="always")
def _offer(
    node: int,
    value: float,
    kind_code: int,
    point_u: float,
    point_v: float,
    point_z: float,
    feature_index: int,
    best: np.ndarray,
    kind: np.ndarray,
    point: np.ndarray,
    feature: np.ndarray,
) -> None:
    """Make (value, kind, finger point, feature) the node's best where value is at least its best so far."""
    if value >= best[node]:
        best[node] = value
        kind[node] = kind_code
        point[node, 0], point[node, 1], point[node, 2] = point_u, point_v, point_z
        feature[node] = feature_index


@numba.njit(cache=True, error_model="numpy")
def offer_face_terms(
    nodes: np.ndarray,
    grid_shape: np.ndarray,
    origin: np.ndarray,
    spacing: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    finger_vertices: np.ndarray,
    vertical_normal_z: float,
    best: np.ndarray,
    kind: np.ndarray,
    point: np.ndarray,
    feature: np.ndarray,
) -> None:
    """A face of the mesh meets the finger vertex o* that maximises alpha . o - L(o), alpha its slope.

    Offers p0_z + alpha . (node + o* - p0_xy) - L(o*) at the nodes inside the face shifted by -o*.

    Args:
        nodes: (n, 2) the grid's nodes, x-major [m].
        grid_shape: (2,) the nodes along x and along y.
        origin: (2,) the first node [m].
        spacing: (2,) the grid's spacing along x and y [m].
        vertices: (nv, 3) the mesh's vertices [m].
        faces: (nf, 3) its triangles.
        finger_vertices: (m, 3) the hull's vertices on the pad's lower surface, (u, v, L) [m].
        vertical_normal_z: faces whose normal's z is smaller than this, relative to its length,
            are vertical and have no face term.
        best, kind, point, feature: the per-node best so far, updated in place.
    """
    nx, ny = grid_shape[0], grid_shape[1]
    for face in range(len(faces)):
        p0, p1, p2 = vertices[faces[face, 0]], vertices[faces[face, 1]], vertices[faces[face, 2]]
        u0, u1, u2 = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
        v0, v1, v2 = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
        normal_x, normal_y, normal_z = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
        length = math.sqrt(normal_x * normal_x + normal_y * normal_y + normal_z * normal_z)
        if not abs(normal_z) > vertical_normal_z * max(length, 1e-300):
            continue
        slope_x, slope_y = -normal_x / normal_z, -normal_y / normal_z  # z = p0_z + slope . (xy - p0_xy)
        vertex, largest = 0, -np.inf
        for k in range(len(finger_vertices)):
            value = slope_x * finger_vertices[k, 0] + slope_y * finger_vertices[k, 1] - finger_vertices[k, 2]
            if value > largest:
                vertex, largest = k, value
        offset_u, offset_v = finger_vertices[vertex, 0], finger_vertices[vertex, 1]
        offset_z = finger_vertices[vertex, 2]
        ax, ay = p0[0] - offset_u, p0[1] - offset_v
        bx, by = p1[0] - offset_u, p1[1] - offset_v
        cx, cy = p2[0] - offset_u, p2[1] - offset_v
        i0, i1 = _index_range(min(ax, bx, cx), max(ax, bx, cx), origin[0], spacing[0], nx)
        j0, j1 = _index_range(min(ay, by, cy), max(ay, by, cy), origin[1], spacing[1], ny)
        if i0 > i1 or j0 > j1:
            continue
        # Borders count, in either orientation, within a relative tolerance of the triangle's area.
        scale = 1e-12 * abs((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                node = i * ny + j
                qx, qy = nodes[node, 0], nodes[node, 1]
                d1 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
                d2 = (cx - bx) * (qy - by) - (cy - by) * (qx - bx)
                d3 = (ax - cx) * (qy - cy) - (ay - cy) * (qx - cx)
                inside = (d1 >= -scale and d2 >= -scale and d3 >= -scale) or (
                    d1 <= scale and d2 <= scale and d3 <= scale
                )
                if not inside:
                    continue
                touch_x, touch_y = qx + offset_u, qy + offset_v
                value = p0[2] + (slope_x * (touch_x - p0[0]) + slope_y * (touch_y - p0[1])) - offset_z
                _offer(node, value, FACE, offset_u, offset_v, offset_z, face, best, kind, point, feature)


@numba.njit(cache=True, error_model="numpy")
def offer_vertex_terms(
    nodes: np.ndarray,
    grid_shape: np.ndarray,
    origin: np.ndarray,
    spacing: np.ndarray,
    vertices: np.ndarray,
    vertex_index: np.ndarray,
    semi_axes: np.ndarray,
    sag: float,
    sector_normals: np.ndarray,
    knots: np.ndarray,
    best: np.ndarray,
    kind: np.ndarray,
    point: np.ndarray,
    feature: np.ndarray,
) -> None:
    """A mesh vertex meets a face of the finger: offer v_z - L(v_xy - node) at the nodes whose footprint holds it.

    Args:
        nodes, grid_shape, origin, spacing: the grid (:func:`offer_face_terms`).
        vertices: (k, 3) the mesh's vertices above the table [m].
        vertex_index: (k,) their rows in the mesh.
        semi_axes: (2,) the pad's semi-axes (a, b) [m].
        sag: the pad's sag [m].
        sector_normals, knots: the pad surface's sides (PadSurface.sector_normals) and ring radii.
        best, kind, point, feature: the per-node best so far, updated in place.
    """
    nx, ny = grid_shape[0], grid_shape[1]
    a, b = semi_axes[0], semi_axes[1]
    for vertex in range(len(vertices)):
        vx, vy, vz = vertices[vertex, 0], vertices[vertex, 1], vertices[vertex, 2]
        i0, i1 = _index_range(vx - a, vx + a, origin[0], spacing[0], nx)
        j0, j1 = _index_range(vy - b, vy + b, origin[1], spacing[1], ny)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                node = i * ny + j
                offset_x, offset_y = vx - nodes[node, 0], vy - nodes[node, 1]
                w_x, w_y = offset_x / a, offset_y / b
                # The smooth pad lies below L, so v_z - sag |w|^2 bounds the term from above: where
                # that cannot reach the node's best so far, the pair cannot win (most pairs: the
                # faces around a vertex usually touch first).
                if vz - sag * (w_x * w_x + w_y * w_y) < best[node]:
                    continue
                s = _gauge(w_x, w_y, sector_normals)
                if not s <= 1.0:
                    continue
                height = sag * _phi(s, knots)
                vertex_row = vertex_index[vertex]
                _offer(node, vz - height, VERTEX, offset_x, offset_y, height, vertex_row, best, kind, point, feature)


@numba.njit(cache=True, error_model="numpy")
def offer_edge_terms(
    nodes: np.ndarray,
    grid_shape: np.ndarray,
    origin: np.ndarray,
    spacing: np.ndarray,
    start: np.ndarray,
    direction: np.ndarray,
    edge_index: np.ndarray,
    semi_axes: np.ndarray,
    sag: float,
    sector_normals: np.ndarray,
    knots: np.ndarray,
    lines: np.ndarray,
    lower_bound: np.ndarray,
    best: np.ndarray,
    kind: np.ndarray,
    point: np.ndarray,
    feature: np.ndarray,
) -> None:
    """A mesh edge crosses an edge of the finger's lower surface (a spoke or a ring): offer its best point.

    Along the edge, start + t direction (t in [0, 1]) seen from the node, the scene height less
    the pad's is concave and piecewise linear: its maximum is at an end of the part inside the
    footprint, at a spoke crossing, or at a ring crossing next to the best of those. Only pairs
    whose upper bound (the same edge against the smooth pad sag |w|^2 <= L) beats
    ``lower_bound`` there are evaluated.

    Args:
        nodes, grid_shape, origin, spacing: the grid (:func:`offer_face_terms`).
        start: (k, 3) each edge's first end [m].
        direction: (k, 3) its second end less its first [m].
        edge_index: (k,) the edges' rows in the list of touchable edges.
        semi_axes, sag, sector_normals, knots: the pad (:func:`offer_vertex_terms`).
        lines: (segments / 2, 2) the unit directions of the spokes' lines, in w.
        lower_bound: (n,) the best face, vertex or table term per node [m].
        best, kind, point, feature: the per-node best so far, updated in place.
    """
    nx, ny = grid_shape[0], grid_shape[1]
    a, b = semi_axes[0], semi_axes[1]
    n_sectors = len(sector_normals)
    n_lines = len(lines)
    n_knots = len(knots)
    t_samples = np.empty(2 + n_lines)
    v_samples = np.empty(2 + n_lines)
    for edge in range(len(start)):
        sx, sy, z0 = start[edge, 0], start[edge, 1], start[edge, 2]
        dx, dy, dz = direction[edge, 0], direction[edge, 1], direction[edge, 2]
        i0, i1 = _index_range(min(sx, sx + dx) - a, max(sx, sx + dx) + a, origin[0], spacing[0], nx)
        j0, j1 = _index_range(min(sy, sy + dy) - b, max(sy, sy + dy) + b, origin[1], spacing[1], ny)
        e0, e1 = dx / a, dy / b  # dw / dt
        ee = e0 * e0 + e1 * e1
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                node = i * ny + j
                c0, c1 = (sx - nodes[node, 0]) / a, (sy - nodes[node, 1]) / b  # w at t = 0
                ce = c0 * e0 + c1 * e1
                # Upper bound: max over t in [0, 1] of z0 + t dz - sag |c + t e|^2 (a concave quadratic).
                t_smooth = _clip_unit((dz - 2.0 * sag * ce) / (2.0 * sag * ee))
                w0, w1 = c0 + t_smooth * e0, c1 + t_smooth * e1
                bound = z0 + t_smooth * dz - sag * (w0 * w0 + w1 * w1)
                # The segment's nearest approach to the pad's centre must lie within the unit disc around D.
                t_near = _clip_unit(-ce / ee)
                w0, w1 = c0 + t_near * e0, c1 + t_near * e1
                if not (bound > lower_bound[node] and w0 * w0 + w1 * w1 <= 1.0):
                    continue
                # The part of the segment inside D: g_k(c) + t g_k(e) <= 1 for every sector k.
                t_low, t_high = -np.inf, np.inf
                outside = False
                for k in range(n_sectors):
                    gc = sector_normals[k, 0] * c0 + sector_normals[k, 1] * c1
                    ge = sector_normals[k, 0] * e0 + sector_normals[k, 1] * e1
                    if ge < 0.0:
                        t_low = max(t_low, (1.0 - gc) / ge)
                    elif ge > 0.0:
                        t_high = min(t_high, (1.0 - gc) / ge)
                    elif gc > 1.0:
                        outside = True  # parallel to a side of D, outside it
                t_low, t_high = max(t_low, 0.0), min(t_high, 1.0)
                if outside or not t_low <= t_high:
                    continue
                # Samples: the two ends inside D, then the crossings with the spokes' lines (where
                # s is the radius; the sign of the radius says which of the two opposite spokes).
                for end in range(2):
                    t = t_low if end == 0 else t_high
                    s = _clip_unit(_gauge(c0 + t * e0, c1 + t * e1, sector_normals))
                    t_samples[end] = t
                    v_samples[end] = z0 + t * dz - sag * _phi(s, knots)
                for line in range(n_lines):
                    l0, l1 = lines[line, 0], lines[line, 1]
                    t = -(c0 * l1 - c1 * l0) / (e0 * l1 - e1 * l0)
                    if math.isfinite(t) and t >= t_low and t <= t_high:
                        radius = abs((c0 + t * e0) * l0 + (c1 + t * e1) * l1)
                        t_samples[2 + line] = t
                        v_samples[2 + line] = z0 + t * dz - sag * _phi(_clip_unit(radius), knots)
                    else:
                        t_samples[2 + line] = np.nan
                        v_samples[2 + line] = -np.inf
                top = 0
                for sample in range(1, 2 + n_lines):
                    if v_samples[sample] > v_samples[top]:
                        top = sample
                best_t, best_value = t_samples[top], v_samples[top]
                # Concave along the segment: the maximum lies between the best sample's neighbours,
                # in at most two sectors, where the function is linear between ring crossings.
                t_previous, t_next = -np.inf, np.inf
                for sample in range(2 + n_lines):
                    t = t_samples[sample]
                    if t < best_t:
                        t_previous = max(t_previous, t)
                    if t > best_t:
                        t_next = min(t_next, t)
                sample_t = best_t
                for side in range(2):
                    t_a, t_b = (t_previous, sample_t) if side == 0 else (sample_t, t_next)
                    if not (math.isfinite(t_a) and math.isfinite(t_b)):
                        continue
                    middle = 0.5 * (t_a + t_b)
                    sector = _sector(c0 + middle * e0, c1 + middle * e1, sector_normals)
                    g_c = c0 * sector_normals[sector, 0] + c1 * sector_normals[sector, 1]
                    g_e = e0 * sector_normals[sector, 0] + e1 * sector_normals[sector, 1]
                    low_t, high_t = min(t_a, t_b), max(t_a, t_b)
                    ring_t, ring_value = np.nan, -np.inf
                    for knot in range(1, n_knots - 1):
                        t = (knots[knot] - g_c) / g_e
                        if math.isfinite(t) and t > low_t and t < high_t:
                            value = z0 + t * dz - sag * (knots[knot] * knots[knot])
                            if value > ring_value:
                                ring_t, ring_value = t, value
                    if ring_value > best_value:
                        best_t, best_value = ring_t, ring_value
                if not math.isfinite(best_value):
                    continue
                w0, w1 = c0 + best_t * e0, c1 + best_t * e1
                height = sag * _phi(_clip_unit(_gauge(w0, w1, sector_normals)), knots)
                _offer(node, best_value, EDGE, w0 * a, w1 * b, height, edge_index[edge], best, kind, point, feature)
