"""Which object an episode shows: one object spec, loaded once, drawn and posed per episode.

A fixed spec (a built-in, a mesh file, ``random:K``) is built once, when the source is made, so
that its errors are raised there; a family (``random`` / ``random-test``) draws a new shape from
the episode's generator at every :meth:`ObjectSource.draw`. With ``random_pose`` every draw is
also turned about z and shifted, from the same generator. The env and the benchmark scan of an
object spec (:func:`tactile_env.ground_truth.scan_object_spec`) both draw their objects here, so
a seed gives both the same mesh.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tactile_env.objects import FAMILY_SPECS, ObjectMesh, make_object
from tactile_env.validation import check_bool, check_number
from tactile_env.workspace import Workspace

#: Tries at a random pose whose footprint stays inside the workspace before giving up.
POSE_TRIES = 100


class ObjectSource:
    """The object of every episode, as one object spec and its loading and pose settings say.

    Args:
        spec: a built-in name, a mesh file path, ``random`` / ``random-test`` (a new procedural
            shape per episode) or ``random:K`` / ``random-test:K`` (shape K of that family).
        workspace: the box the object must fit in.
        fit_mesh: mesh files only: put the mesh on its most stable face and scale it to fit (True),
            or take its coordinates as metres (False).
        mesh_scale: mesh files only: a uniform scale (None, or a finite number > 0).
        random_pose: turn the object by a random yaw and shift it on every draw.
        pose_offset_m: largest shift along x and y for ``random_pose`` [m], a finite number >= 0.

    Raises:
        TypeError: ``spec`` is not a string, or ``fit_mesh`` / ``random_pose`` is not a bool.
        ValueError: a blank spec, a bad ``mesh_scale`` or ``pose_offset_m``, ``fit_mesh`` or
            ``mesh_scale`` given for a family, or an unknown spec or broken mesh
            (from :func:`tactile_env.objects.make_object`).
        FileNotFoundError: a mesh file that does not exist.

    Attributes:
        spec: the spec, stripped.
        base_mesh: the fixed spec's mesh, unposed; None for a family.
    """

    def __init__(
        self,
        spec: str,
        workspace: Workspace,
        *,
        fit_mesh: bool = True,
        mesh_scale: float | None = None,
        random_pose: bool = False,
        pose_offset_m: float = 0.01,
    ) -> None:
        # Every check comes before the mesh is built.
        spec = _check_object_spec(spec)
        check_bool("fit_mesh", fit_mesh)
        check_bool("random_pose", random_pose)
        if mesh_scale is not None:
            check_number("mesh_scale", mesh_scale, strictly_positive=True)
        check_number("pose_offset_m", pose_offset_m, 0.0, unit="m")
        is_family = spec in FAMILY_SPECS
        if is_family and (mesh_scale is not None or not fit_mesh):
            raise ValueError("fit_mesh and mesh_scale apply to mesh files only, not to procedural objects")
        self.spec = spec
        self.workspace = workspace
        self.random_pose = bool(random_pose)
        self.pose_offset_m = float(pose_offset_m)
        self.base_mesh = None if is_family else make_object(spec, workspace, fit=fit_mesh, scale=mesh_scale)

    def draw(self, rng: np.random.Generator) -> ObjectMesh:
        """The object of one episode: a family's shape drawn from ``rng``, then posed from it with ``random_pose``.

        Raises:
            ValueError: with ``random_pose``, no turned footprint of the object fits in the workspace.
        """
        mesh = make_object(self.spec, self.workspace, rng) if self.base_mesh is None else self.base_mesh
        if not self.random_pose:
            return mesh
        # Redraw poses whose turned footprint leaves the workspace: the reconstruction's prior
        # (table height at the border) needs the object inside it.
        for _ in range(POSE_TRIES):
            yaw_rad = float(rng.uniform(-np.pi, np.pi))
            offset_m = rng.uniform(-self.pose_offset_m, self.pose_offset_m, size=2)
            candidate = posed(mesh, yaw_rad, offset_m, self.workspace)
            footprint = candidate.vertices_m[:, :2]
            if np.all(footprint >= self.workspace.low_xy_m) and np.all(footprint <= self.workspace.high_xy_m):
                return candidate
        raise ValueError(f"object {mesh.name!r} does not fit in the workspace when turned; use random_pose=False")


def _check_object_spec(spec: Any) -> str:
    """``spec`` stripped; a TypeError when it is no string, a ValueError when it is blank."""
    allowed = "a built-in name, a mesh path or a random spec"
    if not isinstance(spec, str):
        raise TypeError(f"object must be a string ({allowed}), got {type(spec).__name__}")
    if not spec.strip():
        raise ValueError(f"object must be a non-empty string ({allowed}), got {spec!r}")
    return spec.strip()


def posed(mesh: ObjectMesh, yaw_rad: float, offset_xy_m: np.ndarray, workspace: Workspace) -> ObjectMesh:
    """The mesh turned about the vertical through its footprint centre, then shifted.

    Args:
        mesh: the object.
        yaw_rad: the turn about z [rad].
        offset_xy_m: the shift (x, y) [m], reduced where needed so that the object stays inside
            the workspace.
        workspace: the workspace the object must stay in.

    Returns:
        The posed object.
    """
    centre = 0.5 * (mesh.vertices_m[:, :2].min(axis=0) + mesh.vertices_m[:, :2].max(axis=0))
    cos, sin = math.cos(yaw_rad), math.sin(yaw_rad)
    rotation = np.array([[cos, -sin], [sin, cos]])
    xy = (mesh.vertices_m[:, :2] - centre) @ rotation.T + centre
    low, high = xy.min(axis=0), xy.max(axis=0)
    shift = np.clip(offset_xy_m, workspace.low_xy_m - low, workspace.high_xy_m - high)
    vertices = np.column_stack([xy + shift, mesh.vertices_m[:, 2]])
    return ObjectMesh(
        name=f"{mesh.name}@yaw={yaw_rad:.4f},dx={shift[0]:.4f},dy={shift[1]:.4f}", vertices_m=vertices, faces=mesh.faces
    )
