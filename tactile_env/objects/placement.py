"""Putting an object on the table inside the workspace, and checking that it stays there.

Every object is built in a local frame, then centred (its footprint's bounding box) at the
workspace centre on the table (min z = 0), and refused with a message naming its extent if it
leaves the workspace box.
"""

from __future__ import annotations

import numpy as np

from tactile_env.objects.mesh import ObjectMesh
from tactile_env.workspace import Workspace

FIT_HEIGHT_FRACTION = 0.83
"""Fitted mesh files and procedural shapes are at most this fraction of the workspace height high."""

TOLERANCE_M = 1e-6
"""How far [m] a vertex may lie outside the workspace box, or a mesh taken as it is above the table."""


def centred_on_table(vertices_m: np.ndarray, workspace: Workspace) -> np.ndarray:
    """Translate so the footprint's bounding box is centred in the workspace and min z = 0.

    Args:
        vertices_m: (n_vertices, 3) [m].
        workspace: the box to centre in.

    Returns:
        The translated vertices, (n_vertices, 3) [m], workspace frame.
    """
    low, high = vertices_m.min(axis=0), vertices_m.max(axis=0)
    centre = 0.5 * np.array([workspace.size_x_m, workspace.size_y_m])
    return vertices_m + np.append(centre - 0.5 * (low[:2] + high[:2]), -low[2])


def inside(vertices_m: np.ndarray, workspace: Workspace) -> bool:
    """Whether every vertex lies in the workspace box, within :data:`TOLERANCE_M`.

    Args:
        vertices_m: (n_vertices, 3) [m], workspace frame.
        workspace: the box.

    Returns:
        True if x, y lie in the rectangle and 0 <= z <= height_m.
    """
    low = np.array([0.0, 0.0, 0.0]) - TOLERANCE_M
    high = np.array([workspace.size_x_m, workspace.size_y_m, workspace.height_m]) + TOLERANCE_M
    return bool(np.all(vertices_m >= low) and np.all(vertices_m <= high))


def checked_object(
    name: str, vertices_m: np.ndarray, faces: np.ndarray, workspace: Workspace, what: str, hint: str = ""
) -> ObjectMesh:
    """The object, after checking that it lies in the workspace box.

    Args:
        name: the object's name.
        vertices_m: (n_vertices, 3) [m], workspace frame.
        faces: (n_faces, 3) int64.
        workspace: the box it must lie in.
        what: what the object is, for the message ("built-in object").
        hint: appended to the message: what to do about it.

    Returns:
        The object.

    Raises:
        ValueError: a vertex lies outside the box; the message names the object and both extents.
    """
    if not inside(vertices_m, workspace):
        raise ValueError(
            f"{what} {name!r} spans {describe_bounds(vertices_m)}, outside the workspace "
            f"{describe_workspace(workspace)}{hint}"
        )
    return ObjectMesh(name, vertices_m, faces)


def describe_bounds(vertices_m: np.ndarray) -> str:
    """The vertices' extent along x, y and z in mm, for messages."""
    low, high = vertices_m.min(axis=0) * 1e3, vertices_m.max(axis=0) * 1e3
    return ", ".join(f"{axis} [{lo:.3g}, {hi:.3g}] mm" for axis, lo, hi in zip("xyz", low, high, strict=True))


def describe_workspace(workspace: Workspace) -> str:
    """The workspace box along x, y and z in mm, for messages."""
    return (
        f"x [0, {workspace.size_x_m * 1e3:.3g}], y [0, {workspace.size_y_m * 1e3:.3g}], "
        f"z [0, {workspace.height_m * 1e3:.3g}] mm"
    )
