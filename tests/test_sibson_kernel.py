"""The compiled loops of the reconstruction equal the vectorised formulas they replaced, bit for bit."""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from tactile_env.reconstruction import _Buckets, _TriangulationGeometry
from tactile_env.sibson_kernel import circumcentre_offset, points_in_any_circle, sibson_dense, sibson_sparse


def _vectorised_sibson(geometry, z, queries, in_circle_test):
    """The numpy formulas of the reconstruction before its loops were compiled: every pair at once.

    A pair is (query, triangle) with the query in the circle: strictly by the power test
    (``"power"``, the insertions') or in the closed circle (``"closed"``, a whole grid's); X on
    each edge is the circumcentre of (q, a, w) on the cavity's boundary, else the midpoint.
    """
    if in_circle_test == "power":
        cross_term = queries[:, :1] * geometry.centres[None, :, 0] + queries[:, 1:] * geometry.centres[None, :, 1]
        power = (queries**2).sum(axis=1)[:, None] - 2.0 * cross_term + geometry._centre_power[None, :]
        in_circle = power < 0.0
    else:
        dx = queries[:, :1] - geometry.centres[None, :, 0]
        dy = queries[:, 1:] - geometry.centres[None, :, 1]
        in_circle = dx * dx + dy * dy <= geometry.radii[None, :] * geometry.radii[None, :]
    inside = np.zeros((len(queries), len(geometry.simplices) + 1), dtype=bool)
    inside[:, :-1] = in_circle
    query_index, triangle_index = np.nonzero(inside)
    qx, qy = queries[query_index, :1], queries[query_index, 1:]
    vertices = geometry.simplices[triangle_index]
    corner_x, corner_y = geometry.points[vertices, 0], geometry.points[vertices, 1]
    ax, ay = corner_x[:, [1, 2, 0]], corner_y[:, [1, 2, 0]]
    wx, wy = corner_x[:, [2, 0, 1]], corner_y[:, [2, 0, 1]]
    boundary = ~inside[query_index[:, None], geometry.neighbours[triangle_index]]  # -1: the all-False column
    with np.errstate(divide="ignore", invalid="ignore"):
        offset_x, offset_y = circumcentre_offset(qx, qy, ax, ay, wx, wy)
    edge_x = np.where(boundary, qx + offset_x, 0.5 * (ax + wx))
    edge_y = np.where(boundary, qy + offset_y, 0.5 * (ay + wy))
    ux = geometry.centres[triangle_index, :1] - 0.5 * (qx + corner_x)
    uy = geometry.centres[triangle_index, 1:] - 0.5 * (qy + corner_y)
    vx = edge_x[:, [1, 2, 0]] - edge_x[:, [2, 0, 1]]
    vy = edge_y[:, [1, 2, 0]] - edge_y[:, [2, 0, 1]]
    stolen_area = 0.5 * (ux * vy - uy * vx)
    numerator = np.bincount(query_index, weights=(stolen_area * z[vertices]).sum(axis=1), minlength=len(queries))
    denominator = np.bincount(query_index, weights=stolen_area.sum(axis=1), minlength=len(queries))
    return numerator / denominator


def _sites_and_queries(seed, layout):
    rng = np.random.default_rng(seed)
    corners = np.array([[-0.02, -0.02], [0.12, -0.02], [0.12, 0.12], [-0.02, 0.12]])
    if layout == "random":
        inner = rng.uniform(0.0, 0.1, size=(150, 2))
    else:  # cocircular sites on a grid, the hard case for in-circle tests
        axis = np.linspace(0.0, 0.1, 12)
        inner = np.column_stack([np.repeat(axis, 12), np.tile(axis, 12)])
    sites = np.vstack([corners, inner])
    queries = rng.uniform(0.001, 0.099, size=(400, 2))
    return sites, rng.uniform(0.0, 0.05, size=len(sites)), queries


@pytest.mark.parametrize("layout", ["random", "grid"])
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_sibson_equals_the_vectorised_formulas_bit_for_bit(seed, layout):
    sites, z, queries = _sites_and_queries(seed, layout)
    geometry = _TriangulationGeometry.of_delaunay(Delaunay(sites))
    dense = sibson_dense(queries, geometry.points, geometry._topology, geometry._circles, z)
    buckets = _Buckets(queries, float(np.median(geometry.radii)))
    sparse = sibson_sparse(
        queries,
        buckets.order,
        buckets.starts,
        buckets.low,
        buckets.cell,
        buckets.shape,
        geometry.points,
        geometry._topology,
        geometry._circles,
        z,
    )
    for values, in_circle_test in ((dense, "power"), (sparse, "closed")):
        expected = _vectorised_sibson(geometry, z, queries, in_circle_test)
        assert np.all(np.isfinite(expected))
        np.testing.assert_array_equal(values, expected)


def test_points_in_any_circle_equals_testing_every_point():
    rng = np.random.default_rng(3)
    points = rng.uniform(0.0, 0.1, size=(2000, 2))
    buckets = _Buckets(points, 0.005)
    for count in (1, 5, 40):
        centres = rng.uniform(-0.02, 0.12, size=(count, 2))
        radii = rng.uniform(0.0, 0.03, size=count)
        squared = ((points[:, None, :] - centres[None]) ** 2).sum(axis=2)
        expected = np.flatnonzero(np.any(squared <= radii**2, axis=1))
        found = points_in_any_circle(
            points, buckets.order, buckets.starts, buckets.low, buckets.cell, buckets.shape, centres, radii
        )
        np.testing.assert_array_equal(found, expected)
