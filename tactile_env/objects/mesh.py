"""The triangle mesh of an object resting on the table.

Frame: the workspace frame of :mod:`tactile_env.workspace`: the table top is z = 0, x and y
span the workspace rectangle from its corner at the origin, z points up. Every
:class:`ObjectMesh` is expressed in it, in metres, and rests on the table (min z = 0). The
simulator loads its triangles as a static concave triangle mesh.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import trimesh

Mesh = tuple[np.ndarray, np.ndarray]
"""Vertices (n_vertices, 3) [m] and faces (n_faces, 3) int64 of a triangle mesh."""

_CACHE_RESOLUTION_M = 1e-9


@dataclass(frozen=True, eq=False)
class ObjectMesh:
    """A rigid object resting on the table, as a triangle mesh in the workspace frame.

    The arrays are copied at construction and made read-only, so an instance never changes.

    Attributes:
        name: where the geometry came from: a built-in name ("arch"), a procedural shape
            ("random:train:123", which :func:`~tactile_env.objects.make_object` accepts back)
            or a mesh file path.
        vertices_m: (n_vertices, 3) float64 [m], workspace frame (table top z = 0).
        faces: (n_faces, 3) int64 indices into ``vertices_m``; triangles wound
            counter-clockwise seen from outside (outward normals).

    Raises:
        ValueError: at construction, arrays of the wrong shape, a non-finite vertex, or faces
            that are not integer indices into ``vertices_m``.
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

        Returns:
            40 hexadecimal digits.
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
