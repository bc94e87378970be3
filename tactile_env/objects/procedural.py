"""Procedural shapes for RL training: the "train" and "test" families.

A shape is a union of 1 to 4 closed primitives (boxes, triangular prisms, ramps, smooth cosine
domes), each with a random yaw, footprint sides of 10-60 mm and a height of 5-45 mm, inside
the workspace with a 10 mm margin, resting on the table. Shape number k of family f is drawn
from ``np.random.default_rng([FAMILY_ID[f], k])``: the "train" and "test" families are built
by the same code from disjoint generator streams, so a policy trained on one can be tested on
shapes it never saw.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np
import trimesh

from tactile_env.objects.mesh import Mesh, ObjectMesh
from tactile_env.objects.placement import FIT_HEIGHT_FRACTION, checked_object
from tactile_env.objects.primitives import cosine_dome, extrude_profile
from tactile_env.workspace import Workspace

FAMILY_ID: Mapping[str, int] = MappingProxyType({"train": 0, "test": 1})
"""The first entropy word of each procedural family's generator (see the module docstring)."""

PROCEDURAL_MARGIN_M = 0.010
"""Procedural shapes keep this far from the workspace's sides [m]."""

_Length = Callable[[float], float]
"""Maps a uniform draw in [0, 1) to a length [m]."""


def _box_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    u = gen.random(3)
    half = 0.5 * size_m(u[0])
    return extrude_profile(np.array([-half, half]), np.full(2, height_m(u[2])), size_m(u[1]))


def _prism_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    """A triangular prism lying on a side face: its ridge runs along y, the apex anywhere in the middle half."""
    u = gen.random(4)
    length = size_m(u[0])
    apex = (0.25 + 0.5 * u[3]) * length
    x = np.array([0.0, apex, length]) - 0.5 * length
    return extrude_profile(x, np.array([0.0, height_m(u[2]), 0.0]), size_m(u[1]))


def _ramp_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    """A wedge rising from the table to a vertical back wall."""
    u = gen.random(3)
    half = 0.5 * size_m(u[0])
    return extrude_profile(np.array([-half, half]), np.array([0.0, height_m(u[2])]), size_m(u[1]))


def _bump_primitive(gen: np.random.Generator, size_m: _Length, height_m: _Length) -> Mesh:
    u = gen.random(3)
    return cosine_dome(0.5 * size_m(u[0]), 0.5 * size_m(u[1]), height_m(u[2]))


_PRIMITIVES: Mapping[str, Callable[[np.random.Generator, _Length, _Length], Mesh]] = MappingProxyType(
    {"box": _box_primitive, "prism": _prism_primitive, "ramp": _ramp_primitive, "bump": _bump_primitive}
)
_PRIMITIVE_SIZE_M = (0.010, 0.060)
_PRIMITIVE_HEIGHT_M = (0.005, 0.045)
_PRIMITIVE_SPREAD_M = 0.020
_MAX_PRIMITIVES = 4


def make_procedural(family: str, number: int, workspace: Workspace) -> ObjectMesh:
    """Shape ``number`` of ``family``, named f"random:{family}:{number}", in the workspace frame [m].

    Every draw is a uniform in [0, 1) taken in a fixed order, and only then mapped to
    lengths, so a (family, number) pair consumes its stream the same way in any workspace;
    positions (and, in a workspace too small for them, sizes) follow the workspace.

    Args:
        family: a key of :data:`FAMILY_ID`, "train" or "test".
        number: the shape number, an integer >= 0.
        workspace: the box the shape must fit in.

    Returns:
        The shape, resting on the table at least :data:`PROCEDURAL_MARGIN_M` inside the
        workspace's sides.

    Raises:
        ValueError: the workspace has no room for a primitive inside the margin.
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
    parts_vertices: list[np.ndarray] = []
    parts_faces: list[np.ndarray] = []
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
        parts_vertices.append(np.column_stack([xy + offset, vertices[:, 2]]))
        parts_faces.append(faces)
    # A triangle soup union (overlaps are kept). trimesh.util.concatenate does the same on
    # Trimesh objects; append_faces is its array core, and gives the same arrays bit for bit.
    union_vertices, union_faces = trimesh.util.append_faces(parts_vertices, parts_faces)
    return checked_object(f"random:{family}:{number}", union_vertices, union_faces, workspace, "procedural shape")
