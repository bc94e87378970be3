"""Simplifying a mesh file of many triangles by vertex clustering, before it is fitted and scanned."""

from __future__ import annotations

import math

import numpy as np
import trimesh

MAX_MESH_FACES = 10_000
"""A mesh file with more triangles is simplified to at most this many before it is fitted, simulated and scanned.

A scan's cost grows with the triangles under the pad: the first scan of a 327,680-face sphere
took 117 s; simplified to 18,594 faces 5.4 s, to 9,366 faces 3.6 s (the 1,124-face arch: 2.4 s).
On a sphere fitted to the 49.8 mm height limit this many triangles have sides of about 1.4 mm,
under the 2.5 mm scan grid and the 14.5 x 13 mm pad. Built-in and procedural shapes are never
simplified (they have at most a few thousand).
"""


def simplified(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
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

    Args:
        mesh: a consistently wound mesh, in file units.

    Returns:
        ``mesh`` itself if it is small enough (or has no area), else a new mesh whose triangles
        keep the winding of those they come from.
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
    sums = (
        cell_sums(cluster[faces[:, 0]], quadrics)
        + cell_sums(cluster[faces[:, 1]], quadrics)
        + cell_sums(cluster[faces[:, 2]], quadrics)
    )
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
