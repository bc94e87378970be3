"""The objects that rest on the table: six built-in shapes, mesh files, procedural shapes.

Frame: the workspace frame of :mod:`tactile_env.workspace`: the table top is z = 0, x and y
span the workspace rectangle from its corner at the origin, z points up. Every
:class:`ObjectMesh` is expressed in it, in metres, and rests on the table (min z = 0).

This module is numpy/trimesh only; the simulator loads the triangles it returns as static
concave triangle meshes.

Built-in objects (paper section IV-A, Fig. 4)
---------------------------------------------
The paper's six wooden shapes are described only in words ("deliberately similar"); these are
our reading of them. Each is an extrusion along y of a profile z_top(x) in the x-z plane,
50 mm wide along y, with vertical side walls, a flat bottom on the table and vertical end
walls where the profile does not come down to the table. Each is centred (its footprint's
bounding box) at the workspace centre. Curved profiles are sampled every 0.5 mm along x;
piecewise-linear ones are built from their corners exactly. Below, u = 0 ... length is the
position along x from the object's left end, all sizes in mm:

==============  ==============  =============================================================
name            footprint x*y   top profile z_top(u)
==============  ==============  =============================================================
arch            70 x 50         end walls 20 high, then a circular arc (chord 70, rise 20,
                                radius 40.625) reaching 40 at the centre: smooth arched top.
sawtooth        70 x 50         a 20 high base with four teeth, each 17.5 long, rising
                                linearly from 20 to 30 over 14 and falling back over 3.5.
wave            70 x 50         25 + 10 sin(2 pi u / 70): one smooth peak (35 at u = 17.5)
                                and one smooth trough (15 at u = 52.5); end walls 25 high.
ridge           70 x 50         piecewise linear through (0, 25), (17.5, 35), (52.5, 15),
                                (70, 25): the wave's general shape with a sharp crest and a
                                sharp V-shaped trough.
block           66 x 50         flat top 30 long at 30 high; flat sloped faces with an 18 run
                                (59.0 deg to the table) that meet the table along straight,
                                sharp bottom edges.
rounded_block   79.6 x 50       the block's top and sloped faces, but each sloped face meets
                                the table through a concave circular fillet of radius 12,
                                tangent to the table 6.8 beyond the block's sharp edge and to
                                the sloped face 5.8 above the table.
==============  ==============  =============================================================

The paper says the last two differ only in their bottom edges, one straight and one curved;
a concave fillet is our reading of "curved", chosen because a finger tapping from above can
feel it (a convex rounding under the object would be hidden by the face above it).

Mesh files
----------
``.obj``, ``.stl`` (loaded with trimesh, scenes merged into one mesh) and ``.urdf`` (one mesh
from all ``<collision>`` geometries, see :func:`make_object`). By default the mesh is put on
its most stable face and scaled to fit the workspace; ``fit=False`` takes its coordinates as
metres in the workspace frame.

Procedural shapes
-----------------
For RL training: unions of 1 to 4 closed primitives (boxes, triangular prisms, ramps, smooth
cosine domes), each with a random yaw, footprint sides of 10-60 mm and a height of 5-45 mm,
inside the workspace with a 10 mm margin, resting on the table. Shape number k of family f is
drawn from ``np.random.default_rng([FAMILY_ID[f], k])``: the "train" and "test" families are
built by the same code from disjoint generator streams, so a policy trained on one can be
tested on shapes it never saw.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import trimesh

from tactile_env.workspace import Workspace

OBJECT_NAMES: tuple[str, ...] = ("arch", "sawtooth", "wave", "ridge", "block", "rounded_block")

FAMILY_ID: Mapping[str, int] = MappingProxyType({"train": 0, "test": 1})
"""The first entropy word of each procedural family's generator (see the module docstring)."""

MESH_SUFFIXES: tuple[str, ...] = (".obj", ".stl", ".urdf")

FIT_FILL_FRACTION = 0.7
"""A fitted mesh file's footprint fills at most this fraction of the workspace's x and y."""

FIT_MAX_HEIGHT_M = 0.050
"""A fitted mesh file is at most this high [m], and at most FIT_HEIGHT_FRACTION * height_m."""

FIT_HEIGHT_FRACTION = 0.83

MAX_MESH_FACES = 10_000
"""A mesh file with more triangles is simplified to at most this many before it is fitted, simulated and scanned.

A scan's cost grows with the triangles under the pad: the first scan of a 327,680-face sphere
took 117 s; simplified to 18,594 faces 5.4 s, to 9,366 faces 3.6 s (the 1,124-face arch: 2.4 s).
On a sphere fitted to the 49.8 mm height limit this many triangles have sides of about 1.4 mm,
under the 2.5 mm scan grid and the 14.5 x 13 mm pad. Built-in and procedural shapes are never
simplified (they have at most a few thousand).
"""

PROCEDURAL_MARGIN_M = 0.010
"""Procedural shapes keep this far from the workspace's sides [m]."""

_TOLERANCE_M = 1e-6
_CURVE_STEP_M = 0.0005
_BUILTIN_WIDTH_M = 0.050
_CACHE_RESOLUTION_M = 1e-9

_RANDOM_NAME = re.compile(r"random:(?P<family>train|test):(?P<seed>[^:]*)")
_RANDOM_SPEC = re.compile(r"random(?P<test>-test)?(?::(?P<seed>.*))?")
_SPEC_FORMS = (
    f"a built-in name ({', '.join(OBJECT_NAMES)}), "
    f"a mesh file path ending in {', '.join(MESH_SUFFIXES)}, "
    "or a procedural shape: 'random', 'random-test' (drawn from rng), "
    "'random:SEED', 'random-test:SEED' (SEED an integer >= 0), "
    "'random:A-B', 'random-test:A-B' (shapes A to B) in lists"
)

Mesh = tuple[np.ndarray, np.ndarray]
"""Vertices (n_vertices, 3) [m] and faces (n_faces, 3) int64 of a triangle mesh."""


@dataclass(frozen=True, eq=False)
class ObjectMesh:
    """A rigid object resting on the table, as a triangle mesh in the workspace frame.

    The arrays are copied at construction and made read-only, so an instance never changes.

    Attributes:
        name: where the geometry came from: a built-in name ("arch"), a procedural shape
            ("random:train:123", which :func:`make_object` accepts back) or a mesh file path.
        vertices_m: (n_vertices, 3) float64 [m], workspace frame (table top z = 0).
        faces: (n_faces, 3) int64 indices into ``vertices_m``; triangles wound
            counter-clockwise seen from outside (outward normals).
    """

    name: str
    vertices_m: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        vertices = np.array(self.vertices_m, dtype=np.float64)
        faces_in = np.asarray(self.faces)
        faces = np.array(faces_in, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 3:
            raise ValueError(f"ObjectMesh {self.name!r}: vertices_m must have shape (n >= 3, 3), got {vertices.shape}")
        if not np.all(np.isfinite(vertices)):
            raise ValueError(f"ObjectMesh {self.name!r}: vertices_m must be finite")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError(f"ObjectMesh {self.name!r}: faces must have shape (n >= 1, 3), got {faces.shape}")
        if not np.array_equal(faces, faces_in) or faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError(f"ObjectMesh {self.name!r}: faces must be integer indices in [0, {len(vertices)})")
        vertices.flags.writeable = False
        faces.flags.writeable = False
        object.__setattr__(self, "vertices_m", vertices)
        object.__setattr__(self, "faces", faces)

    def __repr__(self) -> str:
        return (
            f"ObjectMesh(name={self.name!r}, n_vertices={len(self.vertices_m)}, n_faces={len(self.faces)}, "
            f"height_m={self.height_m:.4f})"
        )

    @property
    def bounds_m(self) -> np.ndarray:
        """Axis-aligned bounding box [m], shape (2, 3): row 0 the minimum, row 1 the maximum corner."""
        return np.stack([self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)])

    @property
    def height_m(self) -> float:
        """The highest point above the table top [m]."""
        return float(self.vertices_m[:, 2].max())

    @property
    def footprint_bounds_m(self) -> np.ndarray:
        """The bounding rectangle of the footprint in x, y [m], shape (2, 2): rows minimum, maximum."""
        return self.bounds_m[:, :2]

    def cache_key(self) -> str:
        """Hex SHA-1 of the geometry (vertices rounded to 1e-9 m, and faces): same geometry, same key.

        The name does not enter, so caches (e.g. of ground-truth scans) are shared between
        specs that build the same mesh and invalidated when the geometry changes.
        """
        digest = hashlib.sha1()
        digest.update(np.array(self.vertices_m.shape + self.faces.shape, dtype=np.int64).tobytes())
        vertices_units = np.rint(self.vertices_m / _CACHE_RESOLUTION_M).astype(np.int64)
        digest.update(np.ascontiguousarray(vertices_units).tobytes())
        digest.update(np.ascontiguousarray(self.faces, dtype=np.int64).tobytes())
        return digest.hexdigest()

    def to_trimesh(self) -> trimesh.Trimesh:
        """A trimesh copy of the geometry [m], vertices and faces in the same order."""
        return trimesh.Trimesh(vertices=self.vertices_m.copy(), faces=self.faces.copy(), process=False)


#: The procedural families drawn anew at every episode (each reset draws a fresh shape).
FAMILY_SPECS: tuple[str, ...] = ("random", "random-test")

_SHAPE_RANGE = re.compile(r"(?P<family>random|random-test):(?P<first>\d+)-(?P<last>\d+)")


def expand_object_specs(
    spec: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], *, allow_families: bool = True
) -> list[str]:
    """The one grammar of object lists, used by every entry point (env, benchmark, training).

    A string is split at commas; a sequence is taken entry by entry (use one for paths that
    contain commas). Each entry is stripped, then expanded:

    * ``all``: the six built-ins, :data:`OBJECT_NAMES`;
    * ``random:A-B`` / ``random-test:A-B`` (A <= B, integers >= 0): the fixed shapes A to B,
      inclusive, of the train / test family, ``random:A`` ... ``random:B``;
    * anything else is kept as one object spec, checked by :func:`make_object` when built.

    Arguments:
        spec: the list, as a comma-separated string or a sequence of entries.
        allow_families: accept ``random`` / ``random-test`` (a new shape every episode).
            A benchmark needs fixed objects, so that every agent meets the same ones.

    Raises:
        ValueError: an empty list or entry, an empty range, or a family where none is allowed.
        TypeError: an entry that is not a string or a path.
    """
    if isinstance(spec, str | os.PathLike):
        entries: list[Any] = os.fspath(spec).split(",")
    elif isinstance(spec, Sequence):
        entries = list(spec)
    else:
        raise TypeError(f"an object list must be a string or a sequence of strings, got {spec!r}")
    names: list[str] = []
    for entry in entries:
        if not isinstance(entry, str | os.PathLike):
            raise TypeError(f"object specs must be strings, got {entry!r}")
        entry = os.fspath(entry).strip()
        if not entry:
            raise ValueError(
                f"empty object spec in {spec!r}; expected 'all' or a comma-separated list of {_SPEC_FORMS}"
            )
        if entry in FAMILY_SPECS and not allow_families:
            raise ValueError(
                f"{entry!r} draws a new shape every episode; here the objects must be fixed: "
                f"use {entry}:SEED or a range {entry}:A-B"
            )
        shape_range = _SHAPE_RANGE.fullmatch(entry)
        if shape_range is not None:
            first, last = int(shape_range["first"]), int(shape_range["last"])
            if last < first:
                raise ValueError(f"empty shape range {entry!r}: {last} < {first}")
            names.extend(f"{shape_range['family']}:{k}" for k in range(first, last + 1))
        else:
            names.extend(OBJECT_NAMES if entry == "all" else [entry])
    if not names:
        raise ValueError(f"empty object spec {spec!r}; expected 'all' or a comma-separated list of {_SPEC_FORMS}")
    return names


def make_object(
    spec: str | os.PathLike[str],
    workspace: Workspace,
    rng: np.random.Generator | None = None,
    *,
    fit: bool = True,
    scale: float | None = None,
) -> ObjectMesh:
    """Build the object named by ``spec``, resting on the table inside ``workspace``.

    Args:
        spec: one of

            * a built-in name, one of :data:`OBJECT_NAMES` (sizes in the module docstring),
              centred in the workspace;
            * a path ending in .obj, .stl or .urdf (any case), see "Mesh files" below;
            * "random" / "random-test": a new shape of the train / test family, shape number
              ``k = rng.integers(2**31)``, named f"random:train:{k}" / f"random:test:{k}";
            * "random:SEED" / "random-test:SEED" (SEED an integer >= 0): shape number SEED of
              the train / test family; the names "random:train:SEED" / "random:test:SEED" that
              the shapes carry are accepted too.
        workspace: the box the object must fit in.
        rng: the generator "random" and "random-test" draw the shape number from (the env's
            ``np_random``); unused by the other forms.
        fit: mesh files only: put the mesh on its most stable face and scale it to fit (True),
            or take its coordinates as metres in the workspace frame (False).
        scale: mesh files only: a uniform scale factor (> 0) applied to the file's units,
            replacing the automatic one; the mesh is still rested and centred if ``fit``.

    Mesh files:
        A mesh of more than :data:`MAX_MESH_FACES` triangles is first simplified to at most that
        many by vertex clustering, which keeps flat faces, sharp edges and corners, and stays
        inside the file's bounding box with its lowest point at the file's; the simplified mesh
        is the object, simulated and scanned alike.

        With ``fit=True`` the mesh is turned onto its most probable stable resting pose (the
        quasi-static drop model of trimesh ``compute_stable_poses``, on the convex hull; the
        centre of mass is that of the solid if the mesh is a closed volume, else that of its
        convex hull). If no stable pose can be computed the file's orientation is kept, with a
        ``RuntimeWarning``. It is then turned about z so its footprint's smallest bounding
        rectangle is axis-aligned, long side along x, scaled uniformly so the footprint fills
        at most 70 % of the workspace in x and in y and the height is at most min(50 mm,
        0.83 * height_m) (unless ``scale`` is given), centred in x and y at the workspace
        centre and lowered to min z = 0.

        With ``fit=False`` the coordinates (times ``scale`` if given) are used as they are and
        must lie in the workspace box, resting on the table: x, y inside the rectangle,
        0 <= z <= height_m and min z = 0, each within 1e-6 m.

        A .urdf file is read as one static object: the ``<collision>`` geometries of all links
        (box, cylinder, sphere, and mesh files relative to the URDF's folder, with their
        ``scale``), each placed by its collision ``<origin xyz rpy>`` in its link frame, links
        placed by the ``<origin>`` of the fixed joints along the chain from the root link (a
        link without a parent joint is at the identity). Visual geometry is ignored. Anything
        else that shapes the collision geometry (non-fixed joints, other geometry types,
        ``package://`` mesh paths, non-positive sizes) raises ``ValueError``.

    Returns:
        The object in the workspace frame [m]. Face winding of mesh files is made consistent
        and outward by trimesh ``fix_normals``.

    Raises:
        ValueError: an unknown spec (the message lists the allowed forms), a missing ``rng``
            for "random", an invalid ``scale``, a broken or empty mesh file or one with a
            non-finite vertex, unsupported URDF content, or an object that does not fit in the
            workspace.
        FileNotFoundError: a mesh file (or a mesh a URDF refers to) does not exist.
        TypeError: ``spec`` is not a str or path, or ``rng`` is not a ``numpy.random.Generator``.
    """
    if scale is not None and not (np.isfinite(scale) and scale > 0.0):
        raise ValueError(f"scale must be a finite number > 0 (or None for the automatic fit), got {scale!r}")
    name = os.fspath(spec) if isinstance(spec, str | os.PathLike) else None
    if not isinstance(name, str):
        raise TypeError(f"object spec must be a str or an os.PathLike path, got {spec!r}; expected {_SPEC_FORMS}")
    spec = name.strip()
    builtin = _BUILTIN_PROFILES.get(spec)
    if builtin is not None:
        return _make_builtin(spec, builtin, workspace)
    procedural = _parse_procedural_spec(spec, rng)
    if procedural is not None:
        family, number = procedural
        vertices, faces = _procedural_shape(family, number, workspace)
        return _checked_object(f"random:{family}:{number}", vertices, faces, workspace, "procedural shape")
    loader = _MESH_LOADERS.get(Path(spec).suffix.lower())
    if loader is not None:
        return _make_from_file(Path(spec), loader, workspace, fit=fit, scale=scale)
    raise ValueError(f"unknown object {spec!r}: expected {_SPEC_FORMS}")


# ----------------------------------------------------------------------------------------
# Closed meshes from profiles and height fields (local frames, metres)


def _extrude_profile(x_m: np.ndarray, z_top_m: np.ndarray, width_y_m: float) -> Mesh:
    """The closed solid {x0 <= x <= x1, |y| <= width / 2, 0 <= z <= z_top(x)}, z_top linear between samples.

    Args:
        x_m: strictly increasing sample positions along x [m], at least 2.
        z_top_m: the top's height at each sample [m]; > 0, except that either end may be 0
            (the top then meets the table along a straight edge, with no end wall).
        width_y_m: the extent along y [m], centred on y = 0.

    Returns:
        A watertight mesh with outward (counter-clockwise seen from outside) triangles.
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


def _cosine_dome(semi_x_m: float, semi_y_m: float, height_m: float, n_rings: int = 16, n_sectors: int = 48) -> Mesh:
    """A closed smooth bump: z = height * (1 + cos(pi rho)) / 2 over the ellipse rho <= 1, flat bottom.

    rho = sqrt((x / semi_x)^2 + (y / semi_y)^2); the top meets the table tangentially at the rim.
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


def _quads(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Two triangles per quad a-b-c-d (counter-clockwise seen from the side the normal points to)."""
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])]).astype(np.int64)


def _drop_degenerate(faces: np.ndarray) -> np.ndarray:
    """Remove the triangles that use a vertex twice (left where a profile end touches the table)."""
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return faces[keep]


def _concatenate(meshes: Sequence[Mesh]) -> Mesh:
    """One vertex and face array for several meshes (a triangle soup union; overlaps are kept)."""
    offsets = np.cumsum([0] + [len(vertices) for vertices, _ in meshes[:-1]])
    vertices = np.concatenate([vertices for vertices, _ in meshes])
    faces = np.concatenate([faces + offset for (_, faces), offset in zip(meshes, offsets, strict=True)])
    return vertices, faces


def _samples(start_m: float, stop_m: float, step_m: float = _CURVE_STEP_M) -> np.ndarray:
    """Evenly spaced positions from start to stop inclusive, at most step apart [m]."""
    return np.linspace(start_m, stop_m, max(2, math.ceil((stop_m - start_m) / step_m - 1e-9) + 1))


# ----------------------------------------------------------------------------------------
# The built-in objects: profiles (x [m] from the object's centre, z_top [m])


def _arch_profile() -> tuple[np.ndarray, np.ndarray]:
    half_length, wall, rise = 0.035, 0.020, 0.020
    radius = (half_length**2 + rise**2) / (2.0 * rise)  # circle through both wall tops and the apex
    x = _samples(-half_length, half_length)
    return x, wall + np.sqrt(radius**2 - x**2) - (radius - rise)


def _sawtooth_profile() -> tuple[np.ndarray, np.ndarray]:
    length, n_teeth, base, depth, rise_fraction = 0.070, 4, 0.020, 0.010, 0.8
    tooth = length / n_teeth
    starts = -0.5 * length + tooth * np.arange(n_teeth)
    peaks = starts + rise_fraction * tooth
    x = np.append(np.column_stack([starts, peaks]).ravel(), 0.5 * length)
    z = np.append(np.tile([base, base + depth], n_teeth), base)
    return x, z


def _wave_profile() -> tuple[np.ndarray, np.ndarray]:
    length, middle, amplitude = 0.070, 0.025, 0.010
    x = _samples(-0.5 * length, 0.5 * length)
    return x, middle + amplitude * np.sin(2.0 * np.pi * (x + 0.5 * length) / length)


def _ridge_profile() -> tuple[np.ndarray, np.ndarray]:
    x = np.array([-0.035, -0.0175, 0.0175, 0.035])
    return x, np.array([0.025, 0.035, 0.015, 0.025])


_BLOCK_HALF_TOP_M = 0.015
_BLOCK_RUN_M = 0.018
_BLOCK_HEIGHT_M = 0.030
_FILLET_RADIUS_M = 0.012


def _block_profile() -> tuple[np.ndarray, np.ndarray]:
    toe = _BLOCK_HALF_TOP_M + _BLOCK_RUN_M
    x = np.array([-toe, -_BLOCK_HALF_TOP_M, _BLOCK_HALF_TOP_M, toe])
    return x, np.array([0.0, _BLOCK_HEIGHT_M, _BLOCK_HEIGHT_M, 0.0])


def _rounded_block_profile() -> tuple[np.ndarray, np.ndarray]:
    toe = _BLOCK_HALF_TOP_M + _BLOCK_RUN_M
    slope_angle = math.atan2(_BLOCK_HEIGHT_M, _BLOCK_RUN_M)
    # A circle of radius r tangent to the table and to the sloped face touches each at
    # r tan(angle / 2) from the block's sharp bottom edge; its centre is r above the table.
    tangent = _FILLET_RADIUS_M * math.tan(0.5 * slope_angle)
    centre_x = -toe - tangent
    phi = np.linspace(
        -0.5 * np.pi, slope_angle - 0.5 * np.pi, max(2, math.ceil(_FILLET_RADIUS_M * slope_angle / _CURVE_STEP_M) + 1)
    )
    fillet_x = centre_x + _FILLET_RADIUS_M * np.cos(phi)
    fillet_z = _FILLET_RADIUS_M * (1.0 + np.sin(phi))
    fillet_z[0] = 0.0
    x = np.concatenate([fillet_x, [-_BLOCK_HALF_TOP_M, _BLOCK_HALF_TOP_M], -fillet_x[::-1]])
    z = np.concatenate([fillet_z, [_BLOCK_HEIGHT_M, _BLOCK_HEIGHT_M], fillet_z[::-1]])
    return x, z


_BUILTIN_PROFILES: Mapping[str, Callable[[], tuple[np.ndarray, np.ndarray]]] = MappingProxyType(
    {
        "arch": _arch_profile,
        "sawtooth": _sawtooth_profile,
        "wave": _wave_profile,
        "ridge": _ridge_profile,
        "block": _block_profile,
        "rounded_block": _rounded_block_profile,
    }
)


def _make_builtin(name: str, profile: Callable[[], tuple[np.ndarray, np.ndarray]], workspace: Workspace) -> ObjectMesh:
    vertices, faces = _extrude_profile(*profile(), _BUILTIN_WIDTH_M)
    vertices = _centred_on_table(vertices, workspace)
    return _checked_object(name, vertices, faces, workspace, "built-in object")


# ----------------------------------------------------------------------------------------
# Procedural shapes


def _parse_procedural_spec(spec: str, rng: np.random.Generator | None) -> tuple[str, int] | None:
    """(family, shape number) for a procedural spec, None if ``spec`` is not one."""
    named = _RANDOM_NAME.fullmatch(spec)
    match = named or _RANDOM_SPEC.fullmatch(spec)
    if match is None:
        return None
    family = named["family"] if named else ("test" if match["test"] else "train")
    seed = match["seed"]
    if seed is None:
        if rng is None:
            raise ValueError(f"object spec {spec!r} draws a new shape and needs rng (a numpy.random.Generator)")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        return family, int(rng.integers(2**31))
    if not re.fullmatch(r"\d+", seed.strip()):
        raise ValueError(f"object spec {spec!r}: SEED must be an integer >= 0; expected {_SPEC_FORMS}")
    return family, int(seed)


_Length = Callable[[float], float]
"""Maps a uniform draw in [0, 1) to a length [m]."""


def _box_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    u = gen.random(3)
    half = 0.5 * size_m(u[0])
    return _extrude_profile(np.array([-half, half]), np.full(2, height_m(u[2])), size_m(u[1]))


def _prism_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    """A triangular prism lying on a side face: its ridge runs along y, the apex anywhere in the middle half."""
    u = gen.random(4)
    length = size_m(u[0])
    apex = (0.25 + 0.5 * u[3]) * length
    x = np.array([0.0, apex, length]) - 0.5 * length
    return _extrude_profile(x, np.array([0.0, height_m(u[2]), 0.0]), size_m(u[1]))


def _ramp_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    """A wedge rising from the table to a vertical back wall."""
    u = gen.random(3)
    half = 0.5 * size_m(u[0])
    return _extrude_profile(np.array([-half, half]), np.array([0.0, height_m(u[2])]), size_m(u[1]))


def _bump_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    u = gen.random(3)
    return _cosine_dome(0.5 * size_m(u[0]), 0.5 * size_m(u[1]), height_m(u[2]))


_PRIMITIVES: Mapping[str, Callable[[np.random.Generator, _Length, _Length], Mesh]] = MappingProxyType(
    {"box": _box_primitive, "prism": _prism_primitive, "ramp": _ramp_primitive, "bump": _bump_primitive}
)
_PRIMITIVE_SIZE_M = (0.010, 0.060)
_PRIMITIVE_HEIGHT_M = (0.005, 0.045)
_PRIMITIVE_SPREAD_M = 0.020
_MAX_PRIMITIVES = 4


def _procedural_shape(family: str, number: int, workspace: Workspace) -> Mesh:
    """Shape ``number`` of ``family`` (see the module docstring), in the workspace frame [m].

    Every draw is a uniform in [0, 1) taken in a fixed order, and only then mapped to
    lengths, so a (family, number) pair consumes its stream the same way in any workspace;
    positions (and, in a workspace too small for them, sizes) follow the workspace.
    """
    room = np.array([workspace.size_x_m, workspace.size_y_m]) - 2.0 * PROCEDURAL_MARGIN_M
    if np.any(room < _PRIMITIVE_SIZE_M[0]):
        raise ValueError(
            f"workspace {workspace.size_x_m * 1e3:.0f} x {workspace.size_y_m * 1e3:.0f} mm is too small for procedural "
            f"shapes: they need {_PRIMITIVE_SIZE_M[0] * 1e3:.0f} mm plus a {PROCEDURAL_MARGIN_M * 1e3:.0f} mm "
            "margin on each side"
        )
    max_height = min(_PRIMITIVE_HEIGHT_M[1], FIT_HEIGHT_FRACTION * workspace.height_m)
    min_height = min(_PRIMITIVE_HEIGHT_M[0], max_height)

    def size_m(u: float) -> float:
        return _PRIMITIVE_SIZE_M[0] + u * (_PRIMITIVE_SIZE_M[1] - _PRIMITIVE_SIZE_M[0])

    def height_m(u: float) -> float:
        return min_height + u * (max_height - min_height)

    gen = np.random.default_rng([FAMILY_ID[family], number])
    kinds = tuple(_PRIMITIVES)
    parts: list[Mesh] = []
    anchor_xy = np.zeros(2)
    for index in range(int(gen.integers(1, _MAX_PRIMITIVES + 1))):
        vertices, faces = _PRIMITIVES[kinds[int(gen.integers(len(kinds)))]](gen, size_m, height_m)
        yaw = 2.0 * np.pi * gen.random()
        position_u = gen.random(2)
        cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
        xy = vertices[:, :2] @ np.array([[cos_yaw, sin_yaw], [-sin_yaw, cos_yaw]])
        extent = np.ptp(xy, axis=0)
        xy *= min(1.0, float(np.min(room / extent)))  # shrink what would not fit in the room left
        low = PROCEDURAL_MARGIN_M - xy.min(axis=0)
        high = PROCEDURAL_MARGIN_M + room - xy.max(axis=0)
        if index == 0:
            anchor_xy = low + position_u * (high - low)
            offset = anchor_xy
        else:  # later primitives cluster around the first, so the shape reads as one object
            offset = np.clip(anchor_xy + (2.0 * position_u - 1.0) * _PRIMITIVE_SPREAD_M, low, high)
        parts.append((np.column_stack([xy + offset, vertices[:, 2]]), faces))
    return _concatenate(parts)


# ----------------------------------------------------------------------------------------
# Mesh files


def _load_mesh_file(path: Path) -> trimesh.Trimesh:
    """One triangle mesh from an .obj, .stl (or other trimesh format) file, scenes merged, in file units."""
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    try:
        # trimesh's processing drops non-finite vertices, and the faces that use them, without a
        # word: the file's geometries are read unprocessed, checked, and only then processed and
        # merged as trimesh.load(path, force="mesh") would.
        scene = trimesh.load_scene(path, process=False)
        geometries = [geometry for geometry in scene.geometry.values() if isinstance(geometry, trimesh.Trimesh)]
        n_vertices = sum(len(geometry.vertices) for geometry in geometries)
        n_non_finite = sum(
            int(np.count_nonzero(~np.isfinite(geometry.vertices).all(axis=1))) for geometry in geometries
        )
        if n_non_finite == 0:
            for geometry in geometries:
                geometry.process()
            mesh = scene.to_mesh()
    except Exception as exc:  # trimesh's loaders raise many types on malformed input
        raise ValueError(f"cannot read mesh file {path}: {type(exc).__name__}: {exc}") from exc
    if n_non_finite > 0:
        raise ValueError(
            f"mesh file {path} has non-finite (NaN or inf) coordinates in {n_non_finite} of its {n_vertices} "
            "vertices; every vertex coordinate must be a finite number"
        )
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"mesh file {path} holds no triangles (empty, or not a mesh in that format)")
    return mesh


def _urdf_floats(element: ET.Element, attribute: str, count: int, default: str | None, path: Path) -> np.ndarray:
    text = element.get(attribute, default)
    if text is None:
        raise ValueError(f"URDF {path}: <{element.tag}> needs a {attribute!r} attribute")
    try:
        values = np.array([float(word) for word in text.split()])
    except ValueError:
        raise ValueError(f"URDF {path}: <{element.tag} {attribute}={text!r}> is not a list of numbers") from None
    if len(values) != count or not np.all(np.isfinite(values)):
        raise ValueError(f"URDF {path}: <{element.tag} {attribute}={text!r}> needs {count} finite numbers")
    return values


def _urdf_positive(
    element: ET.Element, attribute: str, count: int, path: Path, default: str | None = None
) -> np.ndarray:
    values = _urdf_floats(element, attribute, count, default, path)
    if np.any(values <= 0.0):
        raise ValueError(f"URDF {path}: <{element.tag} {attribute}> must be > 0, got {element.get(attribute)!r}")
    return values


def _urdf_origin(element: ET.Element | None, path: Path) -> np.ndarray:
    """The 4 x 4 transform of an <origin xyz rpy> (URDF: fixed-axis roll, pitch, yaw; missing -> identity)."""
    if element is None:
        return np.eye(4)
    xyz = _urdf_floats(element, "xyz", 3, "0 0 0", path)
    roll, pitch, yaw = _urdf_floats(element, "rpy", 3, "0 0 0", path)
    transform = trimesh.transformations.euler_matrix(roll, pitch, yaw, "sxyz")
    transform[:3, 3] = xyz
    return transform


def _urdf_box(element: ET.Element, path: Path) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=_urdf_positive(element, "size", 3, path))


def _urdf_cylinder(element: ET.Element, path: Path) -> trimesh.Trimesh:
    (radius,) = _urdf_positive(element, "radius", 1, path)
    (length,) = _urdf_positive(element, "length", 1, path)
    return trimesh.creation.cylinder(radius=radius, height=length, sections=48)


def _urdf_sphere(element: ET.Element, path: Path) -> trimesh.Trimesh:
    (radius,) = _urdf_positive(element, "radius", 1, path)
    return trimesh.creation.icosphere(subdivisions=3, radius=radius)


def _urdf_mesh(element: ET.Element, path: Path) -> trimesh.Trimesh:
    filename = element.get("filename")
    if not filename:
        raise ValueError(f"URDF {path}: <mesh> needs a 'filename' attribute")
    if "://" in filename and not filename.startswith("file://"):
        raise ValueError(f"URDF {path}: mesh filename {filename!r}: only paths relative to the URDF file are supported")
    mesh_path = path.parent / filename.removeprefix("file://")
    if not mesh_path.is_file():
        raise FileNotFoundError(f"mesh file {mesh_path} (referred to by URDF {path}) not found")
    default_scale = "1 1 1"  # the URDF specification's default
    count = 1 if len(element.get("scale", default_scale).split()) == 1 else 3
    scale = _urdf_positive(element, "scale", count, path, default_scale) * np.ones(3)
    mesh = _load_mesh_file(mesh_path)
    mesh.apply_transform(np.diag(np.append(scale, 1.0)))
    return mesh


_URDF_GEOMETRIES: Mapping[str, Callable[[ET.Element, Path], trimesh.Trimesh]] = MappingProxyType(
    {"box": _urdf_box, "cylinder": _urdf_cylinder, "sphere": _urdf_sphere, "mesh": _urdf_mesh}
)


def _load_urdf(path: Path) -> trimesh.Trimesh:
    """One mesh [URDF metres] of all links' collision geometry, links placed by fixed joints."""
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"URDF {path} is not valid XML: {exc}") from exc
    if root.tag != "robot":
        raise ValueError(f"URDF {path}: the root element must be <robot>, got <{root.tag}>")
    links = {link.get("name"): link for link in root.findall("link")}
    parents: dict[str, tuple[str, np.ndarray]] = {}
    for joint in root.findall("joint"):
        joint_name, joint_type = joint.get("name"), joint.get("type")
        if joint_type != "fixed":
            raise ValueError(
                f"URDF {path}: joint {joint_name!r} is {joint_type!r}; only fixed joints are supported "
                "(the object is static)"
            )
        parent, child = joint.find("parent"), joint.find("child")
        parent_name = None if parent is None else parent.get("link")
        child_name = None if child is None else child.get("link")
        if parent_name not in links or child_name not in links:
            raise ValueError(f"URDF {path}: joint {joint_name!r} must join two declared links")
        if child_name in parents:
            raise ValueError(f"URDF {path}: link {child_name!r} has more than one parent joint")
        parents[child_name] = (parent_name, _urdf_origin(joint.find("origin"), path))

    def link_pose(name: str) -> np.ndarray:
        pose, seen = np.eye(4), {name}
        while name in parents:
            name, joint_pose = parents[name]
            if name in seen:
                raise ValueError(f"URDF {path}: the joints form a loop through link {name!r}")
            seen.add(name)
            pose = joint_pose @ pose
        return pose

    parts = []
    for link_name, link in links.items():
        for collision in link.findall("collision"):
            geometry = collision.find("geometry")
            if geometry is None or len(geometry) != 1:
                raise ValueError(f"URDF {path}: a <collision> of link {link_name!r} needs exactly one <geometry> shape")
            shape = geometry[0]
            build = _URDF_GEOMETRIES.get(shape.tag)
            if build is None:
                raise ValueError(
                    f"URDF {path}: link {link_name!r} has collision geometry <{shape.tag}>; "
                    f"supported: {', '.join(_URDF_GEOMETRIES)}"
                )
            mesh = build(shape, path)
            mesh.apply_transform(link_pose(link_name) @ _urdf_origin(collision.find("origin"), path))
            parts.append(mesh)
    if not parts:
        raise ValueError(f"URDF {path} has no <collision> geometry")
    return trimesh.util.concatenate(parts)


_MESH_LOADERS: Mapping[str, Callable[[Path], trimesh.Trimesh]] = MappingProxyType(
    {".obj": _load_mesh_file, ".stl": _load_mesh_file, ".urdf": _load_urdf}
)


def _without_duplicate_faces(faces: np.ndarray) -> np.ndarray:
    """The triangles, those on the same three vertices cancelled in opposite pairs, one kept of the rest.

    Where clustering closes a thin fold, its two sides become one triangle wound both ways: both
    go, so that the surface stays closed and consistently wound. In the original order.
    """
    # A triangle wound like its sorted corners (a cyclic rotation of them) has one descent.
    descents = (faces[:, 0] > faces[:, 1]).astype(int) + (faces[:, 1] > faces[:, 2]) + (faces[:, 2] > faces[:, 0])
    positive = descents == 1
    _, groups = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True)
    groups = groups.ravel()
    balance = np.bincount(groups, np.where(positive, 1.0, -1.0))[groups]
    candidates = np.flatnonzero(np.where(balance > 0.0, positive, ~positive) & (balance != 0.0))
    _, first = np.unique(groups[candidates], return_index=True)
    return faces[np.sort(candidates[first])]


def _simplified(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh, or if it has more than :data:`MAX_MESH_FACES` triangles a coarser one (file units).

    Vertex clustering (Rossignac and Borrel, "Multi-resolution 3D approximations for rendering
    complex scenes", 1993): the vertices in each cube of a uniform grid merge into one of them,
    the one that best fits the planes of the triangles around them (least quadric error,
    Garland and Heckbert, SIGGRAPH 1997), so that corners, sharp edges and flat faces stay
    where they are and every vertex lies on the original surface. Triangles whose corners merge
    vanish. The cube's side starts at sqrt(area / MAX_MESH_FACES) and grows by 20 % until at
    most MAX_MESH_FACES triangles are left. Unlike edge-collapse decimation, this cannot stall
    on long thin triangles: fast-simplification left a 320,000-face cylinder as it was, after
    6 min. The lowest vertex is put back at the original's lowest height (a shift of a fraction
    of a cube), so a mesh that rested on the table still does.
    """
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    if len(faces) <= MAX_MESH_FACES or mesh.area <= 0.0:
        return mesh
    low = vertices.min(axis=0)
    side = math.sqrt(mesh.area / MAX_MESH_FACES)
    while True:
        cells = np.floor((vertices - low) / side).astype(np.int64)
        shape = cells.max(axis=0) + 1
        _, cluster = np.unique((cells[:, 0] * shape[1] + cells[:, 1]) * shape[2] + cells[:, 2], return_inverse=True)
        cluster = cluster.ravel()
        merged = cluster[faces]
        merged = merged[
            (merged[:, 0] != merged[:, 1]) & (merged[:, 1] != merged[:, 2]) & (merged[:, 2] != merged[:, 0])
        ]
        merged = _without_duplicate_faces(merged)
        if len(merged) <= MAX_MESH_FACES:
            break
        side *= 1.2
    n_cells = int(cluster.max()) + 1

    def cell_sums(cells_of_rows: np.ndarray, values: np.ndarray) -> np.ndarray:
        return np.stack([np.bincount(cells_of_rows, column, minlength=n_cells) for column in values.T], axis=1)

    mean = cell_sums(cluster, vertices) / np.bincount(cluster, minlength=n_cells)[:, None]
    # Each triangle adds area * (n . (x - p))^2 to the error of the cells of its corners, with
    # n its normal and p a corner: x^T A x - 2 b . x + c with A = sum area n n^T, b = sum
    # area (n . p) n. Measured from the cell's mean, to keep the digits.
    normals, areas = mesh.face_normals, mesh.area_faces
    offsets = np.einsum("ij,ij->i", normals, vertices[faces[:, 0]])
    quadrics = np.concatenate(
        [
            (areas[:, None, None] * normals[:, :, None] * normals[:, None, :]).reshape(-1, 9),
            (areas * offsets)[:, None] * normals,
        ],
        axis=1,
    )
    sums = sum(cell_sums(cluster[faces[:, corner]], quadrics) for corner in range(3))
    matrices = sums[:, :9].reshape(-1, 3, 3)
    gradients = sums[:, 9:] - np.einsum("nij,nj->ni", matrices, mean)
    from_mean = vertices - mean[cluster]
    error = np.einsum("ni,nij,nj->n", from_mean, matrices[cluster], from_mean) - 2.0 * np.einsum(
        "ni,ni->n", gradients[cluster], from_mean
    )
    # Among vertices that fit equally well (on a flat face), the one nearest the mean.
    spread = 1e-3 * np.trace(matrices, axis1=1, axis2=2)[cluster] / 3.0
    order = np.lexsort((error + spread * np.einsum("ni,ni->n", from_mean, from_mean), cluster))
    _, first = np.unique(cluster[order], return_index=True)
    used, new_faces = np.unique(merged, return_inverse=True)
    points = vertices[order[first]][used]
    points[:, 2] += low[2] - points[:, 2].min()
    return trimesh.Trimesh(vertices=points, faces=new_faces.reshape(-1, 3))


def _stable_pose(hull: trimesh.Trimesh, centre: np.ndarray) -> np.ndarray:
    """The 4 x 4 transform that rests a convex hull on its most probable stable face (hull units).

    The quasi-static drop model of Goldberg et al. ("Part pose statistics: estimators and
    experiments", IEEE Trans. Robot. Autom. 1999), as trimesh ``compute_stable_poses`` has it
    (same pose on clean meshes), but vectorised (trimesh copies the hull once per stable face:
    136 s for a 20,480-face sphere) and robust where trimesh is not: on a box whose faces are
    split into many triangles, triangles that tip onto each other keep trimesh from adding up
    the probabilities, and near-degenerate ones make them NaN, so it rests the box on a small
    face or finds no pose.

    The body first lands on the hull face that a ray from the centre of mass in a uniformly
    random direction meets: the probability is the face's solid angle seen from the centre over
    4 pi. A face is stable if the centre's projection onto its plane lies inside it; else the
    body turns about the edge that the line from the face's centroid to that projection
    crosses, onto the next face. Stable faces whose normals agree to 1e-3 are one resting pose,
    and their probabilities add.

    Raises:
        ValueError: the hull is not closed or the centre is not inside it.
    """
    n_faces = len(hull.faces)
    normals = np.asarray(hull.face_normals)
    triangles = np.asarray(hull.triangles)
    if np.any(np.einsum("ij,ij->i", centre - triangles.mean(axis=1), normals) >= 0.0):
        raise ValueError("the centre of mass is not inside the convex hull")
    # Solid angle of each face seen from the centre (Van Oosterom and Strackee, IEEE Trans.
    # Biomed. Eng. 1983): tan(omega / 2) = |a . (b x c)| / (abc + (a.b)c + (a.c)b + (b.c)a).
    a, b, c = (triangles[:, k] - centre for k in range(3))
    la, lb, lc = (np.linalg.norm(corner, axis=1) for corner in (a, b, c))
    triple = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    denominator = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", a, c) * lb
        + np.einsum("ij,ij->i", b, c) * la
    )
    probability = np.arctan2(triple, denominator) / (2.0 * np.pi)
    heights = np.einsum("ij,ij->i", normals, centre - triangles[:, 0])
    projected = centre - heights[:, None] * normals
    with np.errstate(divide="ignore", invalid="ignore"):  # degenerate triangles: handled below
        barycentric = trimesh.triangles.points_to_barycentric(triangles, projected)
    # Edge k of a face is the one opposite its corner k; the line from the centroid (all
    # barycentric coordinates 1/3) to the projection leaves across the edge of the smallest one.
    # A degenerate triangle (a sliver of nearly collinear hull points) passes the body on
    # across its longest edge, to the face it lies along.
    edge_lengths = np.linalg.norm(triangles[:, [2, 0, 1]] - triangles[:, [1, 2, 0]], axis=2)
    degenerate = ~np.all(np.isfinite(barycentric), axis=1)
    exit_edge = np.where(degenerate, np.argmax(edge_lengths, axis=1), np.argmin(np.nan_to_num(barycentric), axis=1))
    edges = np.sort(np.asarray(hull.faces)[:, [[1, 2], [2, 0], [0, 1]]].reshape(-1, 2), axis=1)
    _, edge_ids = np.unique(edges, axis=0, return_inverse=True)
    edge_ids = edge_ids.ravel()
    if np.any(np.bincount(edge_ids) != 2):
        raise ValueError("the convex hull is not a closed surface")
    pairs = np.argsort(edge_ids, kind="stable").reshape(-1, 2)
    across = np.empty(len(edges), dtype=np.int64)
    across[pairs[:, 0]], across[pairs[:, 1]] = pairs[:, 1] // 3, pairs[:, 0] // 3
    faces_index = np.arange(n_faces)
    stable = ~degenerate & np.all(barycentric >= 0.0, axis=1)
    successor = np.where(stable, faces_index, across[3 * faces_index + exit_edge])
    # Follow the toppling to its end by pointer doubling; a cycle (nearly coplanar faces, each
    # tipping onto the next) ends at its largest face, by rank: 0 for the largest.
    by_size = np.lexsort((faces_index, -np.asarray(hull.area_faces)))
    target, best_rank = successor, np.argsort(by_size)
    for _ in range(max(1, math.ceil(math.log2(n_faces))) + 1):
        best_rank = np.minimum(best_rank, best_rank[target])
        target = target[target]
    rest = by_size[best_rank[target]]
    rest_probability = np.bincount(rest, probability, minlength=n_faces)
    resting = np.flatnonzero(rest_probability > 0.0)
    _, pose_ids = np.unique(np.round(normals[resting], 3) + 0.0, axis=0, return_inverse=True)
    pose_ids = pose_ids.ravel()
    best_pose = int(np.argmax(np.bincount(pose_ids, rest_probability[resting])))
    normal = normals[resting[np.flatnonzero(pose_ids == best_pose)[0]]]
    # trimesh's frame for the pose: the face's normal points down, x is horizontal.
    z_axis = -normal
    x_axis = np.array([-z_axis[1], z_axis[0], 0.0])
    x_axis = np.array([1.0, 0.0, 0.0]) if np.linalg.norm(x_axis) == 0.0 else x_axis / np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    transform = np.eye(4)
    transform[:3, :3] = np.array([x_axis, y_axis / np.linalg.norm(y_axis), z_axis])
    transform[2, 3] = -trimesh.transform_points(hull.vertices, transform)[:, 2].min()
    return transform


def _rest_on_stable_face(mesh: trimesh.Trimesh, path: Path) -> np.ndarray:
    """The vertices turned onto the mesh's most probable stable pose (file units)."""
    try:
        # A rigid body on a plane touches it only at points of its convex hull, so it rests on a
        # face of its hull: the poses are those of the hull.
        hull = mesh.convex_hull
        centre_of_mass = mesh.center_mass if mesh.is_volume else hull.center_mass
        if not np.all(np.isfinite(centre_of_mass)):
            raise ValueError("the centre of mass is not finite")
        transform = _stable_pose(hull, centre_of_mass)
    except Exception as exc:  # degenerate hulls make qhull and trimesh raise various types
        warnings.warn(f"{path}: no stable pose ({exc}); keeping the file's orientation", RuntimeWarning, stacklevel=3)
        return np.array(mesh.vertices)
    return trimesh.transform_points(mesh.vertices, transform)


def _align_footprint(vertices: np.ndarray) -> np.ndarray:
    """Turn about z so the footprint's smallest bounding rectangle is axis-aligned, long side along x."""
    try:
        transform, extents = trimesh.bounds.oriented_bounds_2D(vertices[:, :2])
    except Exception:  # a footprint of zero area has no rectangle to align; keep it as it is
        return vertices
    angle = math.atan2(transform[1, 0], transform[0, 0]) + (0.5 * math.pi if extents[1] > extents[0] else 0.0)
    cos_a, sin_a = math.cos(angle), math.sin(angle)
    rotation = np.array([[cos_a, -sin_a, 0.0], [sin_a, cos_a, 0.0], [0.0, 0.0, 1.0]])
    return vertices @ rotation.T


def _make_from_file(
    path: Path, loader: Callable[[Path], trimesh.Trimesh], workspace: Workspace, *, fit: bool, scale: float | None
) -> ObjectMesh:
    mesh = loader(path)
    mesh.fix_normals(multibody=True)
    mesh = _simplified(mesh)  # after fixing the winding, which its triangles keep
    faces = np.array(mesh.faces, dtype=np.int64)
    if not fit:
        vertices = np.array(mesh.vertices) * (1.0 if scale is None else scale)
        if not _inside(vertices, workspace) or abs(vertices[:, 2].min()) > _TOLERANCE_M:
            units = "metres" if scale is None else f"metres after scaling by {scale:g}"
            raise ValueError(
                f"mesh file {path} with fit=False (coordinates taken as {units}) "
                f"spans {_describe_bounds(vertices)}; it must lie inside the workspace "
                f"{_describe_workspace(workspace)} and rest on the table (min z = 0); "
                "use fit=True to place and scale it automatically"
            )
        return ObjectMesh(str(path), vertices, faces)
    spread = np.linalg.svd(mesh.vertices - mesh.vertices.mean(axis=0), compute_uv=False)
    if spread[-1] <= 1e-6 * spread[0]:
        raise ValueError(f"mesh file {path} is flat (all its vertices lie in one plane): it has no volume to rest")
    vertices = _align_footprint(_rest_on_stable_face(mesh, path))
    extents = np.ptp(vertices, axis=0)
    fit_scale = scale
    if scale is None:
        max_height = min(FIT_MAX_HEIGHT_M, FIT_HEIGHT_FRACTION * workspace.height_m)
        room = np.array([FIT_FILL_FRACTION * workspace.size_x_m, FIT_FILL_FRACTION * workspace.size_y_m, max_height])
        scale = float(np.min(room / extents))
    vertices = _centred_on_table(vertices * scale, workspace)
    hint = "" if fit_scale is None else "; choose a smaller scale, or scale=None to fit it automatically"
    return _checked_object(str(path), vertices, faces, workspace, f"mesh file scaled by {scale:g}", hint)


# ----------------------------------------------------------------------------------------
# Placement and checks


def _centred_on_table(vertices: np.ndarray, workspace: Workspace) -> np.ndarray:
    """Translate so the footprint's bounding box is centred in the workspace and min z = 0."""
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    centre = 0.5 * np.array([workspace.size_x_m, workspace.size_y_m])
    return vertices + np.append(centre - 0.5 * (low[:2] + high[:2]), -low[2])


def _inside(vertices: np.ndarray, workspace: Workspace) -> bool:
    low = np.array([0.0, 0.0, 0.0]) - _TOLERANCE_M
    high = np.array([workspace.size_x_m, workspace.size_y_m, workspace.height_m]) + _TOLERANCE_M
    return bool(np.all(vertices >= low) and np.all(vertices <= high))


def _checked_object(
    name: str, vertices: np.ndarray, faces: np.ndarray, workspace: Workspace, what: str, hint: str = ""
) -> ObjectMesh:
    """The object, after checking that it lies in the workspace box (else ValueError naming it)."""
    if not _inside(vertices, workspace):
        raise ValueError(
            f"{what} {name!r} spans {_describe_bounds(vertices)}, outside the workspace "
            f"{_describe_workspace(workspace)}{hint}"
        )
    return ObjectMesh(name, vertices, faces)


def _describe_bounds(vertices: np.ndarray) -> str:
    low, high = vertices.min(axis=0) * 1e3, vertices.max(axis=0) * 1e3
    return ", ".join(f"{axis} [{lo:.3g}, {hi:.3g}] mm" for axis, lo, hi in zip("xyz", low, high, strict=True))


def _describe_workspace(workspace: Workspace) -> str:
    return (
        f"x [0, {workspace.size_x_m * 1e3:.3g}], y [0, {workspace.size_y_m * 1e3:.3g}], "
        f"z [0, {workspace.height_m * 1e3:.3g}] mm"
    )
