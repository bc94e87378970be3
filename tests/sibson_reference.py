"""An independent exact Sibson interpolant, by clipping Voronoi cells as polygons.

Slow (O(n^2) per query) and written for clarity: the reference for the vectorised code.
"""

from __future__ import annotations

import numpy as np


def _clip(polygon: list[np.ndarray], normal: np.ndarray, offset: float) -> list[np.ndarray]:
    """Keep the part of a convex polygon with normal . x <= offset (Sutherland-Hodgman)."""
    result: list[np.ndarray] = []
    for k, current in enumerate(polygon):
        previous = polygon[k - 1]
        current_in = normal @ current <= offset
        previous_in = normal @ previous <= offset
        if current_in != previous_in:
            t = (offset - normal @ previous) / (normal @ (current - previous))
            result.append(previous + t * (current - previous))
        if current_in:
            result.append(current)
    return result


def _area(polygon: list[np.ndarray]) -> float:
    if len(polygon) < 3:
        return 0.0
    points = np.array(polygon)
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _cell(site: np.ndarray, others: np.ndarray, box: float) -> list[np.ndarray]:
    """Voronoi cell of ``site`` among ``others``, clipped to a square of half-side ``box``."""
    polygon = [np.array(corner, dtype=float) for corner in ((-box, -box), (box, -box), (box, box), (-box, box))]
    for other in others:
        # |x - site|^2 <= |x - other|^2  <=>  2 (other - site) . x <= |other|^2 - |site|^2
        polygon = _clip(polygon, 2.0 * (other - site), other @ other - site @ site)
    return polygon


def sibson_reference(xy: np.ndarray, z: np.ndarray, query: np.ndarray, box: float = 1e3) -> float:
    """Sibson's interpolant at one query strictly inside the convex hull of distinct sites ``xy``."""
    query_cell = _cell(query, xy, box)
    weights = np.zeros(len(xy))
    for a in range(len(xy)):
        stolen = query_cell
        for b in range(len(xy)):
            if b != a and stolen:
                stolen = _clip(stolen, 2.0 * (xy[b] - xy[a]), xy[b] @ xy[b] - xy[a] @ xy[a])
        weights[a] = _area(stolen)
    return float(weights @ z / weights.sum())
