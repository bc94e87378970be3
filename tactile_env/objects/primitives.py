"""Closed triangle meshes from profiles and height fields, in local frames [m].

The built-in objects and the procedural primitives are made from these: an extrusion of a
top profile z_top(x) along y, and a smooth cosine dome. Every mesh returned is watertight,
its triangles wound counter-clockwise seen from outside (outward normals).
"""

from __future__ import annotations

import math

import numpy as np

from tactile_env.objects.mesh import Mesh

CURVE_STEP_M = 0.0005
"""Curved profiles are sampled at most this far apart along x [m]."""


def extrude_profile(x_m: np.ndarray, z_top_m: np.ndarray, width_y_m: float) -> Mesh:
    """The closed solid {x0 <= x <= x1, |y| <= width / 2, 0 <= z <= z_top(x)}, z_top linear between samples.

    Args:
        x_m: strictly increasing sample positions along x [m], at least 2.
        z_top_m: the top's height at each sample [m]; > 0, except that either end may be 0
            (the top then meets the table along a straight edge, with no end wall).
        width_y_m: the extent along y [m], centred on y = 0.

    Returns:
        A watertight mesh with outward (counter-clockwise seen from outside) triangles.

    Raises:
        ValueError: fewer than 2 samples, x not increasing, or a height out of range.
    """
    x_m = np.asarray(x_m, dtype=float)
    z_top_m = np.asarray(z_top_m, dtype=float)
    n = len(x_m)
    if n < 2 or np.any(np.diff(x_m) <= 0.0) or np.any(z_top_m[1:-1] <= 0.0) or np.any(z_top_m < 0.0):
        raise ValueError("profile needs >= 2 increasing x samples and z > 0 except at the ends")
    half = 0.5 * width_y_m
    top_lo = np.arange(n)
    top_hi = n + top_lo
    has_wall = z_top_m > 0.0
    n_bottom = int(has_wall.sum())
    bottom_lo = top_lo.copy()
    bottom_hi = top_hi.copy()
    bottom_lo[has_wall] = 2 * n + np.arange(n_bottom)
    bottom_hi[has_wall] = 2 * n + n_bottom + np.arange(n_bottom)
    vertices = np.concatenate(
        [
            np.column_stack([x_m, np.full(n, -half), z_top_m]),
            np.column_stack([x_m, np.full(n, half), z_top_m]),
            np.column_stack([x_m[has_wall], np.full(n_bottom, -half), np.zeros(n_bottom)]),
            np.column_stack([x_m[has_wall], np.full(n_bottom, half), np.zeros(n_bottom)]),
        ]
    )
    i, j = np.arange(n - 1), np.arange(1, n)
    faces = [
        _quads(top_lo[i], top_lo[j], top_hi[j], top_hi[i]),  # top, normal +z
        _quads(bottom_lo[i], bottom_hi[i], bottom_hi[j], bottom_lo[j]),  # bottom, -z
        _quads(bottom_lo[i], bottom_lo[j], top_lo[j], top_lo[i]),  # side wall y = -half, -y
        _quads(bottom_hi[j], bottom_hi[i], top_hi[i], top_hi[j]),  # side wall y = +half, +y
        _quads(bottom_hi[:1], bottom_lo[:1], top_lo[:1], top_hi[:1]),  # end wall x = x0, -x
        _quads(bottom_lo[-1:], bottom_hi[-1:], top_hi[-1:], top_lo[-1:]),  # end wall x = x1, +x
    ]
    return vertices, _drop_degenerate(np.concatenate(faces))


def cosine_dome(semi_x_m: float, semi_y_m: float, height_m: float, n_rings: int = 16, n_sectors: int = 48) -> Mesh:
    """A closed smooth bump: z = height * (1 + cos(pi rho)) / 2 over the ellipse rho <= 1, flat bottom.

    rho = sqrt((x / semi_x)^2 + (y / semi_y)^2); the top meets the table tangentially at the rim.

    Args:
        semi_x_m: the footprint ellipse's semi-axis along x [m].
        semi_y_m: its semi-axis along y [m].
        height_m: the apex's height above the table [m].
        n_rings: rings of vertices from the apex to the rim.
        n_sectors: vertices per ring.

    Returns:
        A watertight mesh with outward triangles, centred on the origin, resting on z = 0.
    """
    rho = np.arange(1, n_rings + 1) / n_rings
    phi = 2.0 * np.pi * np.arange(n_sectors) / n_sectors
    rho_grid, phi_grid = np.meshgrid(rho, phi, indexing="ij")
    rings = np.column_stack(
        [
            (semi_x_m * rho_grid * np.cos(phi_grid)).ravel(),
            (semi_y_m * rho_grid * np.sin(phi_grid)).ravel(),
            (0.5 * height_m * (1.0 + np.cos(np.pi * rho_grid))).ravel(),
        ]
    )
    rings[-n_sectors:, 2] = 0.0
    apex, bottom_centre = 0, 1 + len(rings)
    vertices = np.concatenate([[[0.0, 0.0, height_m]], rings, [[0.0, 0.0, 0.0]]])
    ring_index = 1 + np.arange(n_rings * n_sectors).reshape(n_rings, n_sectors)
    k, k_next = np.arange(n_sectors), (np.arange(n_sectors) + 1) % n_sectors
    inner, outer = ring_index[:-1], ring_index[1:]
    faces = [
        np.column_stack([np.full(n_sectors, apex), ring_index[0, k], ring_index[0, k_next]]),
        _quads(inner[:, k].ravel(), outer[:, k].ravel(), outer[:, k_next].ravel(), inner[:, k_next].ravel()),
        np.column_stack([np.full(n_sectors, bottom_centre), ring_index[-1, k_next], ring_index[-1, k]]),
    ]
    return vertices, np.concatenate(faces)


def samples(start_m: float, stop_m: float, step_m: float = CURVE_STEP_M) -> np.ndarray:
    """Evenly spaced positions from start to stop inclusive, at most step apart [m].

    Args:
        start_m: the first position [m].
        stop_m: the last position [m], > start_m.
        step_m: the largest spacing [m].

    Returns:
        At least 2 positions [m], shape (n,).
    """
    return np.linspace(start_m, stop_m, max(2, math.ceil((stop_m - start_m) / step_m - 1e-9) + 1))


def _quads(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Two triangles per quad a-b-c-d (counter-clockwise seen from the side the normal points to)."""
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])]).astype(np.int64)


def _drop_degenerate(faces: np.ndarray) -> np.ndarray:
    """Remove the triangles that use a vertex twice (left where a profile end touches the table)."""
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return faces[keep]
