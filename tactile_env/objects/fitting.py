"""Turning a mesh file into an object on the table: rest it, turn it, scale it, centre it.

The file is read (:mod:`tactile_env.objects.files`), its winding made consistent and outward
(trimesh ``fix_normals``), and simplified if it is large
(:mod:`tactile_env.objects.simplification`). By default (``fit=True``) it is then put on its
most probable stable face, turned so its footprint's long side lies along x, scaled to fill
at most :data:`FIT_FILL_FRACTION` of the workspace in x and y and to be at most
min(:data:`FIT_MAX_HEIGHT_M`, :data:`~tactile_env.objects.placement.FIT_HEIGHT_FRACTION` *
height_m) high, and centred on the table; with ``fit=False`` its coordinates are taken as
metres in the workspace frame. The rules in full are those of
:func:`tactile_env.objects.make_object`'s "Mesh files" section.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from tactile_env.objects.mesh import ObjectMesh
from tactile_env.objects.placement import (
    FIT_HEIGHT_FRACTION,
    TOLERANCE_M,
    centred_on_table,
    checked_object,
    describe_bounds,
    describe_workspace,
    inside,
)
from tactile_env.objects.simplification import simplified
from tactile_env.workspace import Workspace

FIT_FILL_FRACTION = 0.7
"""A fitted mesh file's footprint fills at most this fraction of the workspace's x and y."""

FIT_MAX_HEIGHT_M = 0.050
"""A fitted mesh file is at most this high [m], and at most FIT_HEIGHT_FRACTION * height_m."""


def make_from_file(
    path: Path, loader: Callable[[Path], trimesh.Trimesh], workspace: Workspace, *, fit: bool, scale: float | None
) -> ObjectMesh:
    """The object of a mesh file, named by its path (see the module docstring).

    Args:
        path: the mesh file.
        loader: its reader, one of :data:`~tactile_env.objects.files.MESH_LOADERS`.
        workspace: the box the object must fit in.
        fit: rest, turn, scale and centre the mesh (True), or take its coordinates as metres (False).
        scale: a uniform factor (> 0) on the file's units, replacing the automatic one; None for
            the automatic one with ``fit``, for 1 without.

    Returns:
        The object in the workspace frame [m].

    Raises:
        ValueError: the mesh is flat, or does not fit in the workspace (or, with ``fit=False``,
            does not rest on the table); and whatever ``loader`` raises.
        FileNotFoundError: from ``loader``.
    """
    mesh = loader(path)
    mesh.fix_normals(multibody=True)
    mesh = simplified(mesh)  # after fixing the winding, which its triangles keep
    faces = np.array(mesh.faces, dtype=np.int64)
    if not fit:
        vertices = np.array(mesh.vertices) * (1.0 if scale is None else scale)
        if not inside(vertices, workspace) or abs(vertices[:, 2].min()) > TOLERANCE_M:
            units = "metres" if scale is None else f"metres after scaling by {scale:g}"
            raise ValueError(
                f"mesh file {path} with fit=False (coordinates taken as {units}) "
                f"spans {describe_bounds(vertices)}; it must lie inside the workspace "
                f"{describe_workspace(workspace)} and rest on the table (min z = 0); "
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
    vertices = centred_on_table(vertices * scale, workspace)
    hint = "" if fit_scale is None else "; choose a smaller scale, or scale=None to fit it automatically"
    return checked_object(str(path), vertices, faces, workspace, f"mesh file scaled by {scale:g}", hint)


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

    Args:
        hull: a closed convex mesh.
        centre: the centre of mass, shape (3,), inside ``hull``.

    Returns:
        The transform, shape (4, 4), that puts the resting face at z = 0, the body above it.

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
        # stacklevel 3: the warning points at the caller of make_from_file, make_object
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
