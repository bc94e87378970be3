"""The reconstruction on known answers: exact Sibson, linear precision, degenerate inputs, increments."""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from tactile_env.reconstruction import (
    IncrementalNaturalNeighbour,
    merge_duplicates,
    natural_neighbour,
    rmse_mm,
)
from tactile_env.surface_estimate import table_prior_xy_m
from tactile_env.workspace import Workspace

from .sibson_reference import sibson_reference


def _inside_hull(xy, queries):
    return queries[Delaunay(xy).find_simplex(queries) >= 0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_independent_exact_sibson(seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 0.1, size=(25, 2))
    z = rng.normal(size=25)
    queries = _inside_hull(xy, rng.uniform(0.0, 0.1, size=(60, 2)))
    assert len(queries) > 20
    ours = natural_neighbour(xy, z, queries)
    reference = np.array([sibson_reference(xy, z, q) for q in queries])
    np.testing.assert_allclose(ours, reference, atol=1e-9, rtol=0)


def test_matches_reference_on_cocircular_grid_data():
    # Grid data are co-circular in every cell: the triangulation is ambiguous, Sibson is not.
    axis = np.linspace(0.0, 0.04, 5)
    xy = np.column_stack([g.ravel() for g in np.meshgrid(axis, axis, indexing="ij")])
    z = np.sin(60 * xy[:, 0]) + xy[:, 1] ** 2 * 100
    queries = np.random.default_rng(3).uniform(0.001, 0.039, size=(30, 2))
    ours = natural_neighbour(xy, z, queries)
    reference = np.array([sibson_reference(xy, z, q) for q in queries])
    np.testing.assert_allclose(ours, reference, atol=1e-9, rtol=0)


def test_reproduces_linear_functions_and_planes_exactly():
    rng = np.random.default_rng(4)
    xy = rng.uniform(0.0, 0.13, size=(80, 2))
    plane = lambda p: 0.3 * p[:, 0] - 0.2 * p[:, 1] + 0.01  # noqa: E731
    queries = _inside_hull(xy, rng.uniform(0.0, 0.13, size=(500, 2)))
    np.testing.assert_allclose(natural_neighbour(xy, plane(xy), queries), plane(queries), atol=1e-12)


def test_queries_on_data_points_return_their_values():
    rng = np.random.default_rng(5)
    xy = rng.uniform(size=(20, 2))
    z = rng.normal(size=20)
    np.testing.assert_allclose(natural_neighbour(xy, z, xy), z, atol=1e-12)


def test_duplicates_are_merged_by_their_mean():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    z = np.array([0.0, 0.0, 0.0, 1.0, 3.0])
    merged_xy, merged_z = merge_duplicates(xy, z)
    assert len(merged_xy) == 4
    assert merged_z[-1] == pytest.approx(2.0)
    values = natural_neighbour(xy, z, np.array([[1.0, 1.0], [0.5, 0.5]]))
    assert np.all(np.isfinite(values))
    assert values[0] == pytest.approx(2.0)


def test_fewer_than_three_points_and_collinear_points():
    queries = np.array([[0.0, 0.0], [0.5, 0.3], [2.0, 2.0], [-1.0, 0.0]])
    assert np.all(natural_neighbour(np.array([[0.2, 0.2]]), np.array([3.0]), queries) == 3.0)
    two = natural_neighbour(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.0, 2.0]), queries)
    np.testing.assert_allclose(two, [0.0, 1.0, 2.0, 0.0])
    line = natural_neighbour(np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]]), np.array([0.0, 1.0, 2.0]), queries)
    assert np.all(np.isfinite(line))
    np.testing.assert_allclose(line, [0.0, 0.8, 2.0, 0.0])
    with pytest.raises(ValueError, match="at least one"):
        natural_neighbour(np.zeros((0, 2)), np.zeros(0), queries)


def test_outside_the_hull_is_continuous_and_finite():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    z = np.array([0.0, 1.0, 2.0, 3.0])
    queries = np.array([[-0.5, 0.5], [0.5, 1.5], [0.0, 0.5]])
    np.testing.assert_allclose(natural_neighbour(xy, z, queries), [1.0, 2.5, 1.0])


def test_bad_input_says_what_was_wrong():
    with pytest.raises(ValueError, match="shape"):
        natural_neighbour(np.zeros((3, 3)), np.zeros(3), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="finite"):
        natural_neighbour(np.array([[0.0, 0.0], [1.0, np.nan], [0.0, 1.0]]), np.zeros(3), np.zeros((1, 2)))


def test_incremental_surface_equals_full_recomputation():
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    surface = IncrementalNaturalNeighbour(workspace.query_xy_m, padding, np.zeros(len(padding)))
    rng = np.random.default_rng(6)
    sites = rng.uniform(size=(40, 2)) * workspace.high_xy_m
    sites[10] = sites[3]  # a repeated contact
    heights = rng.uniform(0.0, 0.04, size=40)
    for k in range(40):
        surface.add(sites[k], heights[k])
        if k in (0, 2, 10, 39):
            full = natural_neighbour(
                np.vstack([padding, sites[: k + 1]]),
                np.concatenate([np.zeros(len(padding)), heights[: k + 1]]),
                workspace.query_xy_m,
            )
            np.testing.assert_allclose(surface.values, full, atol=1e-12)
    surface.reset()
    assert np.all(surface.values == 0.0)


def test_rmse_in_millimetres():
    assert rmse_mm(np.full(4, 0.003), np.zeros(4)) == pytest.approx(3.0)
    assert rmse_mm(np.zeros(4), np.zeros(4)) == 0.0
