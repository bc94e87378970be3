"""The vertical tap computed from the geometry alone: the fast benchmark scan, without pybullet.

A tap descends vertically, so where the simulated fingertip first touches the scene depends only
on two surfaces: the scene (the object's triangle mesh on the table, z = 0) and the lower surface
of the fingertip's collision hull. This module computes that first touch exactly for every node
of a grid at once (the loops over (feature, node) pairs compiled in :mod:`tactile_env.touch_kernel`),
then the press and the reported contact of the tap with the model the per-tap path follows
whenever pybullet reports one contact point.

The fingertip's lower surface
-----------------------------
``FingerConfig.hull_vertices_m`` puts the pad's vertices on the paraboloid
``z = sag |w|^2``, ``w = (u / a, v / b)``, at the centre and on ``rings`` concentric rings of
``segments`` vertices each at radii ``j / rings``. The lower convex hull of points on a paraboloid
projects onto their Delaunay triangulation; the quadrilaterals between two rings are isosceles
trapezoids, hence cocircular, so the hull's lower faces are the centre's triangles and those
planar trapezoids. With ``s(w)`` the gauge of the regular ``segments``-gon (the polygonal radius,
``max_k w . m_k / cos(pi / segments)``, ``m_k`` the mid-directions of the sectors) the lower
surface is

    L(o) = sag * phi(s(w)),   phi = the piecewise-linear interpolation of s^2 at s = j / rings,

over the footprint ``D = {s <= 1}``; ``L >= sag |w|^2`` (the smooth pad) everywhere (tested
against the convex hull itself).

The first touch
---------------
The finger, its lowest point at height h above node n, touches a scene point p when
``p_z = h + L(p_xy - n)``; the first touch is ``h(n) = max_p p_z - L(p_xy - n)`` over the scene
points above the footprint, and at least 0 (the table). Split by triangle T of the mesh: on T
(the plane ``z = alpha . xy + beta``) the function ``alpha . o - L(o)`` is concave, so its maximum
over ``D ∩ (T - n)`` is either its unconstrained maximum over D, at the finger vertex
``o*(alpha)`` that maximises ``alpha . o - L(o)`` (when ``n + o*`` lies in T: a face of the
mesh meets a vertex of the finger), or lies on T's boundary (a segment from that maximum to any
point of the constrained set leaves T through an edge, and the function does not decrease
along it). On an edge, a concave piecewise-linear function of the edge parameter, the maximum
is at an end (a mesh vertex meets a face of the finger), or where the edge crosses an edge of
the finger's lower surface: a spoke (between sectors) or a ring (between bands). So

    h(n) = max(0, face terms, vertex terms, edge terms),

each evaluated exactly (tested against a brute force over every pair of features of the mesh and
of the hull). Edge terms are evaluated only where an upper bound (the smooth pad ``sag |w|^2``
below L) can beat the best face or vertex term, which leaves few; on a closed, consistently
oriented mesh the edges between coplanar faces and in creases are left out, since on either side
of them the scene rises at least as fast.

The press and the reported contact
----------------------------------
The per-tap path (:meth:`tactile_env.finger.Finger.tap`) stops its search within
``contact_tolerance_m`` above the first touch; starting half a tolerance above an exact estimate,
as it does, it stops there at once, so the touch height here is ``h + tolerance / 2``. It then
presses until the force estimated from the taxels exceeds the threshold: here with one contact
point, at the touching point of the finger, carrying the whole force ``stiffness * press``, which
is what the per-tap path computes when pybullet reports one point. The reported contact is the
fingertip at detection (``contact_report="fingertip"``) or the touched point of the surface
(``"surface"``): for a face, the pressed finger vertex projected onto the face's plane (where
pybullet's one point lies); for a mesh vertex, that vertex; on an edge, the touching point of the
edge at first touch.

How far it is from the per-tap scan
-----------------------------------
Where the per-tap tap meets one contact point on a face or the table and its search ends within
its tolerance of the exact first touch, the two agree within 0.05 mm (tested on the six built-in
objects and on procedural shapes of both families; a few µm in practice). Elsewhere they differ,
for two reasons that belong to pybullet, not to the geometry:

- pybullet's closest-point queries between the convex fingertip and the triangle mesh miss some
  contacts with mesh edges and corners (the arch's end edges, the block's top corners), so the
  per-tap search stops with the finger up to 0.42 mm inside the object;
- where the pressed pad meets several triangles (across an edge, a crease, the 0.5 mm strips of
  a curved mesh), pybullet reports one point per triangle and the per-tap path averages them,
  weighted by their penetration, and presses by their taxel readings.

Measured over the six built-ins and six procedural shapes at the 2.5 mm spacing: with
``"fingertip"``, 0.5-4 % of the nodes differ by more than 0.05 mm, by at most 0.64 mm, and the
benchmark surfaces by at most 0.025 mm RMS; with ``"surface"``, 3-32 % of the nodes differ by more
than 0.05 mm, by up to 7 mm (beside walls, where pybullet's averaged point lies on the wall), and
the benchmark surfaces by up to 0.21 mm RMS. So the per-tap scan stays the benchmark's default,
and this one is an option for training on many new shapes (``scan_method="height_field"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tactile_env import touch_kernel
from tactile_env.finger import HULL_RINGS, HULL_SEGMENTS, TAXEL_MAX, FingerConfig

#: Triangles whose normal's z component is smaller than this, relative to its length, are taken
#: as vertical (they have no face term; their edges and vertices still count).
VERTICAL_NORMAL_Z = 1e-9
#: Kinds of the feature pair that touches first, in :attr:`VerticalTouch.kind`.
TABLE, FACE, VERTEX, EDGE = touch_kernel.TABLE, touch_kernel.FACE, touch_kernel.VERTEX, touch_kernel.EDGE


@dataclass(frozen=True)
class PadSurface:
    """The lower surface L(o) of the fingertip's collision hull, fingertip frame [m].

    Attributes:
        semi_axes_m: the pad's semi-axes (a, b) along u and v [m].
        sag_m: the pad's sag, L on the rim [m].
        segments: vertices per ring of the hull.
        rings: rings of vertices between the centre and the rim.
    """

    semi_axes_m: tuple[float, float]
    sag_m: float
    segments: int = HULL_SEGMENTS
    rings: int = HULL_RINGS

    @classmethod
    def of(cls, finger: FingerConfig) -> PadSurface:
        """The lower surface of the hull that :class:`tactile_env.finger.Finger` simulates for ``finger``."""
        return cls(finger.semi_axes_m, finger.pad_sag_m)

    @cached_property
    def sector_normals(self) -> np.ndarray:
        """(segments, 2): m_k / cos(pi / segments), so that the gauge is max_k w . row_k."""
        mid = 2.0 * np.pi * (np.arange(self.segments) + 0.5) / self.segments
        return np.column_stack([np.cos(mid), np.sin(mid)]) / np.cos(np.pi / self.segments)

    @cached_property
    def spokes(self) -> np.ndarray:
        """(segments, 2): unit directions of the vertices' angles, in w = (u / a, v / b)."""
        angle = 2.0 * np.pi * np.arange(self.segments) / self.segments
        return np.column_stack([np.cos(angle), np.sin(angle)])

    @cached_property
    def knots(self) -> np.ndarray:
        """(rings + 1,): the ring radii j / rings in the gauge, from 0 to 1."""
        return np.arange(self.rings + 1) / self.rings

    @cached_property
    def lower_vertices_m(self) -> np.ndarray:
        """(1 + rings * segments, 3): the hull's vertices on the lower surface, (u, v, L) [m]."""
        a, b = self.semi_axes_m
        radii = self.knots[1:]
        u = (a * radii[:, None] * self.spokes[None, :, 0]).ravel()
        v = (b * radii[:, None] * self.spokes[None, :, 1]).ravel()
        height = (self.sag_m * radii[:, None] ** 2 * np.ones(self.segments)).ravel()
        return np.vstack([np.zeros((1, 3)), np.column_stack([u, v, height])])

    def scaled(self, offset_m: np.ndarray) -> np.ndarray:
        """The offsets (..., 2) [m] in the unit frame w = (u / a, v / b)."""
        return np.asarray(offset_m) / np.asarray(self.semi_axes_m)

    def sector(self, w_x: np.ndarray, w_y: np.ndarray) -> np.ndarray:
        """The sector (between two spokes) holding each point w (0 .. segments - 1)."""
        angle = np.arctan2(w_y, w_x)
        return np.floor(angle * (self.segments / (2.0 * np.pi))).astype(np.int64) % self.segments

    def gauge(self, w_x: np.ndarray, w_y: np.ndarray) -> np.ndarray:
        """The polygonal radius s(w) of points w = (w_x, w_y): 1 on the footprint's border."""
        normal = self.sector_normals[self.sector(w_x, w_y)]
        return w_x * normal[..., 0] + w_y * normal[..., 1]

    def phi(self, s: np.ndarray) -> np.ndarray:
        """The piecewise-linear interpolation of s^2 at the ring radii, for 0 <= s <= 1."""
        band = np.clip(np.floor(np.asarray(s) * self.rings), 0, self.rings - 1).astype(np.int64)
        r0, r1 = self.knots[band], self.knots[band + 1]
        return (r0 + r1) * s - r0 * r1

    def height_m(self, offset_m: np.ndarray) -> np.ndarray:
        """L at offsets (..., 2) [m] from the pad's lowest point [m] (defined on the footprint, s <= 1)."""
        w = self.scaled(offset_m)
        return self.sag_m * self.phi(self.gauge(w[..., 0], w[..., 1]))


@dataclass(frozen=True)
class VerticalTouch:
    """Where a vertical descent of the fingertip first touches the scene, per node.

    Attributes:
        height_m: (n,) height of the pad's lowest point at the first touch [m].
        kind: (n,) which features touch: ``TABLE``, ``FACE`` (a mesh face and a finger vertex),
            ``VERTEX`` (a mesh vertex and a finger face) or ``EDGE`` (a mesh edge and an edge of
            the finger's lower surface).
        finger_point_m: (n, 3) the touching point of the fingertip, fingertip frame [m].
        face_normal: (n, 3) for ``FACE`` touches the unit normal of the face (z >= 0), else (0, 0, 1).
    """

    height_m: np.ndarray
    kind: np.ndarray
    finger_point_m: np.ndarray
    face_normal: np.ndarray

    def surface_point_m(self, nodes_xy_m: np.ndarray) -> np.ndarray:
        """(n, 3): the touched point of the scene at first touch, world frame [m]."""
        return np.column_stack([nodes_xy_m, self.height_m]) + self.finger_point_m


class _Grid:
    """A regular grid of nodes x_i = x0 + i * spacing, y_j = y0 + j * spacing, x-major."""

    def __init__(self, nodes_xy_m: np.ndarray) -> None:
        xs, ys = np.unique(nodes_xy_m[:, 0]), np.unique(nodes_xy_m[:, 1])
        self.nx, self.ny = len(xs), len(ys)
        self.origin_m = np.array([xs[0], ys[0]])
        self.spacing_m = np.array([xs[1] - xs[0] if self.nx > 1 else 1.0, ys[1] - ys[0] if self.ny > 1 else 1.0])
        self.nodes_xy_m = nodes_xy_m
        expected = (
            np.column_stack([np.repeat(np.arange(self.nx), self.ny), np.tile(np.arange(self.ny), self.nx)])
            * self.spacing_m
            + self.origin_m
        )
        if len(nodes_xy_m) != self.nx * self.ny or not np.allclose(expected, nodes_xy_m, rtol=0.0, atol=1e-12):
            raise ValueError("the nodes must form a regular grid, x-major (as scan_grid_xy_m gives them)")

    def nodes_in_boxes(self, low_m: np.ndarray, high_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(box index, node index) of every node inside each box [low, high] (k, 2)."""
        i0 = np.ceil((low_m[:, 0] - self.origin_m[0]) / self.spacing_m[0] - 1e-9).astype(np.int64)
        i1 = np.floor((high_m[:, 0] - self.origin_m[0]) / self.spacing_m[0] + 1e-9).astype(np.int64)
        j0 = np.ceil((low_m[:, 1] - self.origin_m[1]) / self.spacing_m[1] - 1e-9).astype(np.int64)
        j1 = np.floor((high_m[:, 1] - self.origin_m[1]) / self.spacing_m[1] + 1e-9).astype(np.int64)
        i0, j0 = np.maximum(i0, 0), np.maximum(j0, 0)
        i1, j1 = np.minimum(i1, self.nx - 1), np.minimum(j1, self.ny - 1)
        width, height = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
        counts = width * height
        box = np.repeat(np.arange(len(low_m)), counts)
        if len(box) == 0:
            return box, box
        # Position of each pair within its box, then its (i, j) inside the box.
        start = np.cumsum(counts) - counts
        local = np.arange(len(box)) - np.repeat(start, counts)
        rows = np.maximum(height, 1)[box]
        i = i0[box] + local // rows
        j = j0[box] + local % rows
        return box, i * self.ny + j


def vertical_touch(nodes_xy_m: np.ndarray, vertices_m: np.ndarray, faces: np.ndarray, pad: PadSurface) -> VerticalTouch:
    """The exact first touch of a vertical descent at every node of a regular grid.

    The face and vertex terms are offered to every node first; the edge terms then only where
    they can beat those (module docstring). The loops are compiled (:mod:`tactile_env.touch_kernel`).

    Args:
        nodes_xy_m: (n, 2) the nodes, a regular grid x-major (:func:`tactile_env.workspace.scan_grid_xy_m`) [m].
        vertices_m: (nv, 3) the object mesh's vertices, world frame [m].
        faces: (nf, 3) its triangles (any orientation; a triangle soup is fine).
        pad: the fingertip's lower surface.

    Returns:
        The first touch per node (the table z = 0 where the object is out of reach).
    """
    nodes_xy_m = np.ascontiguousarray(nodes_xy_m, dtype=float)
    vertices_m = np.asarray(vertices_m, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    grid = _Grid(nodes_xy_m)
    n = len(nodes_xy_m)
    # The best pair per node so far: its value, kind, touching point of the finger and feature.
    best_m = np.full(n, -np.inf)
    kind = np.full(n, TABLE, dtype=np.int64)
    finger_point_m = np.zeros((n, 3))
    feature = np.full(n, -1, dtype=np.int64)
    state = (best_m, kind, finger_point_m, feature)
    grid_arguments = (nodes_xy_m, np.array([grid.nx, grid.ny], dtype=np.int64), grid.origin_m, grid.spacing_m)
    semi_axes = np.asarray(pad.semi_axes_m, dtype=float)
    pad_arguments = (semi_axes, float(pad.sag_m), pad.sector_normals, pad.knots)
    touch_kernel.offer_face_terms(
        *grid_arguments, vertices_m, faces, np.ascontiguousarray(pad.lower_vertices_m), VERTICAL_NORMAL_Z, *state
    )
    touch_vertices = np.unique(faces)
    touch_vertices = touch_vertices[vertices_m[touch_vertices, 2] > 0.0]
    touch_kernel.offer_vertex_terms(
        *grid_arguments, np.ascontiguousarray(vertices_m[touch_vertices]), touch_vertices, *pad_arguments, *state
    )
    lower_bound_m = best_m.copy()
    edge_start_m, edge_direction_m, edge_index = _edge_features(vertices_m, faces)
    spoke_lines = np.ascontiguousarray(pad.spokes[: pad.segments // 2])
    touch_kernel.offer_edge_terms(
        *grid_arguments, edge_start_m, edge_direction_m, edge_index, *pad_arguments, spoke_lines, lower_bound_m, *state
    )
    on_table = ~(best_m > 0.0)
    kind[on_table] = TABLE
    finger_point_m[on_table] = 0.0
    height_m = np.where(on_table, 0.0, best_m)
    face_normal = np.zeros((n, 3))
    face_normal[:, 2] = 1.0
    is_face = kind == FACE
    if np.any(is_face):
        face_normal[is_face] = _unit_up_normals(vertices_m, faces[feature[is_face]])
    return VerticalTouch(height_m, kind, finger_point_m, face_normal)


def _unit_up_normals(vertices_m: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p0, p1, p2 = (vertices_m[faces[:, k]] for k in range(3))
    normal = np.cross(p1 - p0, p2 - p0)
    normal *= np.where(normal[:, 2:3] < 0.0, -1.0, 1.0)
    return normal / np.linalg.norm(normal, axis=1, keepdims=True)


def _in_triangle(q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Whether points q lie in triangles (a, b, c), borders included (either orientation)."""
    d1 = _cross2(b - a, q - a)
    d2 = _cross2(c - b, q - b)
    d3 = _cross2(a - c, q - c)
    scale = 1e-12 * np.abs(_cross2(b - a, c - a))
    return ((d1 >= -scale) & (d2 >= -scale) & (d3 >= -scale)) | ((d1 <= scale) & (d2 <= scale) & (d3 <= scale))


def _cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _touchable_edges(vertices_m: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The mesh's edges (k, 2) that a first touch can lie on.

    On a closed, consistently oriented mesh, an edge between coplanar faces or in a crease
    (a reflex edge) never holds a first touch that a face, a vertex or another edge does not
    hold as well: on either side the scene rises at least as fast. Those are left out; on any
    other mesh every edge is kept.
    """
    half_edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    opposite = np.concatenate([faces[:, 2], faces[:, 0], faces[:, 1]])
    low, high = half_edges.min(axis=1), half_edges.max(axis=1)
    keys = low * (int(faces.max()) + 1) + high
    order = np.argsort(keys, kind="stable")
    keys_sorted = keys[order]
    starts = np.flatnonzero(np.r_[True, keys_sorted[1:] != keys_sorted[:-1]])
    edges = np.column_stack([low[order[starts]], high[order[starts]]])
    counts = np.diff(np.r_[starts, len(keys)])
    p0, p1, p2 = (vertices_m[faces[:, k]] for k in range(3))
    signed_volume = np.einsum("ij,ij->", p0, np.cross(p1, p2)) / 6.0
    if not np.all(counts == 2) or signed_volume <= 0.0:
        return edges
    first, second = order[0::2], order[1::2]  # the two half-edges of each edge, edge by edge
    if not np.all(half_edges[first, 0] == half_edges[second, 1]):
        return edges  # not consistently oriented
    a, b = vertices_m[half_edges[first, 0]], vertices_m[half_edges[first, 1]]
    normal = np.cross(b - a, vertices_m[opposite[first]] - a)
    other = vertices_m[opposite[second]] - a
    bend = np.einsum("ij,ij->i", other, normal)
    scale = np.linalg.norm(normal, axis=1) * np.linalg.norm(other, axis=1)
    return edges[bend < -1e-9 * scale]


def _edge_features(vertices_m: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh's edges an edge term can lie on: above the table and not vertical.

    Returns:
        Each edge's first end (k, 3) [m], its second end less the first (k, 3) [m], and its row in
        :func:`_touchable_edges` (k,).
    """
    edges = _touchable_edges(vertices_m, faces)
    start, end = vertices_m[edges[:, 0]], vertices_m[edges[:, 1]]
    direction = end - start
    keep = (np.maximum(start[:, 2], end[:, 2]) > 0.0) & (np.hypot(direction[:, 0], direction[:, 1]) > 1e-12)
    return np.ascontiguousarray(start[keep]), np.ascontiguousarray(direction[keep]), np.flatnonzero(keep)


def taxel_weights(finger: FingerConfig, local_m: np.ndarray) -> np.ndarray:
    """Kernel weights (k, 12) of points (k, 3) in the fingertip frame, per taxel, as the finger reads them."""
    taxels = finger.taxel_positions_m()
    squared = ((local_m[:, None, :] - taxels[None, :, :]) ** 2).sum(axis=2)
    return np.exp(-squared / (2.0 * finger.taxel_spread_m**2))


def press_m(finger: FingerConfig, local_m: np.ndarray) -> np.ndarray:
    """The press past first touch at which each tap registers, with one contact point (k, 3) [m].

    The per-tap path's iteration (``Finger._press``) with every reading taken from one contact
    point at ``local_m`` (fingertip frame) carrying the whole force ``stiffness * press``.
    """
    centre_weight_sum = float(taxel_weights(finger, np.zeros((1, 3))).sum())
    force_per_reading = 1.0 / (finger.gain_per_n * centre_weight_sum)
    weights = taxel_weights(finger, local_m)
    sensitivity = np.maximum(weights.sum(axis=1) / centre_weight_sum, 0.05)
    threshold_n, max_press_m = finger.force_threshold_n, finger.max_press_m
    press = np.minimum(1.02 * threshold_n / (finger.stiffness_n_m * sensitivity), max_press_m)

    def force(press: np.ndarray) -> np.ndarray:
        readings = finger.gain_per_n * (weights * (finger.stiffness_n_m * press)[:, None])
        return np.rint(np.clip(readings, 0.0, TAXEL_MAX)).sum(axis=1) * force_per_reading

    force_n = force(press)
    for _ in range(12):
        going = (force_n < threshold_n) & (press < max_press_m)
        if not np.any(going):
            break
        with np.errstate(divide="ignore"):
            ratio = np.where(force_n > 0.0, threshold_n / force_n, 4.0)
        press = np.where(going, np.minimum(press * np.minimum(np.maximum(1.05 * ratio, 1.05), 4.0), max_press_m), press)
        force_n = np.where(going, force(press), force_n)
    return press


def scan_contacts(
    nodes_xy_m: np.ndarray,
    vertices_m: np.ndarray,
    faces: np.ndarray,
    finger: FingerConfig,
    contact_report: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free taps at every node of a regular grid, computed from the geometry.

    Args:
        nodes_xy_m: (n, 2) the nodes, a regular grid x-major [m].
        vertices_m: (nv, 3) the object mesh's vertices, world frame [m].
        faces: (nf, 3) its triangles.
        finger: the fingertip.
        contact_report: which position each tap reports (:data:`tactile_env.finger.CONTACT_REPORTS`).

    Returns:
        The reported contacts (n, 3) [m] and whether each touched the object (n,).
    """
    nodes_xy_m = np.asarray(nodes_xy_m, dtype=float)
    touch = vertical_touch(nodes_xy_m, vertices_m, faces, PadSurface.of(finger))
    # The per-tap search stops half a tolerance above an exact start (module docstring).
    touch_height_m = touch.height_m + 0.5 * finger.contact_tolerance_m
    press = press_m(finger, touch.finger_point_m)
    detection_m = touch_height_m - press
    if contact_report == "fingertip":
        return np.column_stack([nodes_xy_m, detection_m]), touch.kind != TABLE
    touched_m = touch.surface_point_m(nodes_xy_m)
    pressed_m = np.column_stack([nodes_xy_m, detection_m]) + touch.finger_point_m
    # A face: the pressed finger vertex projected onto the face's plane; elsewhere the touched point.
    normal = touch.face_normal
    along = np.einsum("ij,ij->i", touched_m - pressed_m, normal)
    contacts = np.where((touch.kind == FACE)[:, None], pressed_m + along[:, None] * normal, touched_m)
    return contacts, touch.kind != TABLE


def surface_heights_m(nodes_xy_m: np.ndarray, vertices_m: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The height of the scene's upper surface at every node of a regular grid [m]: what vertical rays hit.

    Args:
        nodes_xy_m: (n, 2) a regular grid, x-major [m].
        vertices_m: (nv, 3) the object mesh's vertices, world frame [m].
        faces: (nf, 3) its triangles.

    Returns:
        (n,) the highest triangle above each node, or the table (0) [m].
    """
    nodes_xy_m = np.asarray(nodes_xy_m, dtype=float)
    vertices_m = np.asarray(vertices_m, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    grid = _Grid(nodes_xy_m)
    p0, p1, p2 = (vertices_m[faces[:, k]] for k in range(3))
    normal = np.cross(p1 - p0, p2 - p0)
    upright = np.abs(normal[:, 2]) > VERTICAL_NORMAL_Z * np.maximum(np.linalg.norm(normal, axis=1), 1e-300)
    p0, p1, p2, normal = p0[upright], p1[upright], p2[upright], normal[upright]
    corners = np.stack([p0[:, :2], p1[:, :2], p2[:, :2]], axis=1)
    box, node = grid.nodes_in_boxes(corners.min(axis=1), corners.max(axis=1))
    q = nodes_xy_m[node]
    inside = _in_triangle(q, corners[box, 0], corners[box, 1], corners[box, 2])
    box, node, q = box[inside], node[inside], q[inside]
    slope = -normal[box, :2] / normal[box, 2:3]
    height = p0[box, 2] + np.einsum("ij,ij->i", slope, q - p0[box, :2])
    heights = np.zeros(len(nodes_xy_m))
    np.maximum.at(heights, node, height)
    return heights
