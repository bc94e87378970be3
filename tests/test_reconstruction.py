"""The reconstruction on known answers: exact Sibson, linear precision, degenerate inputs, increments."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay

from tactile_env import reconstruction
from tactile_env.reconstruction import (
    DUPLICATE_TOLERANCE_M,
    IncrementalNaturalNeighbour,
    _inserted_into_base,
    _TriangulationGeometry,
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


def test_incremental_contacts_on_query_points_take_their_values():
    # The incremental surface keeps which queries lie on a site, site by site; natural_neighbour
    # searches them afresh. Contacts exactly on queries, within the tolerance of one, and a later
    # contact nearer to a query than an earlier one (both kept: more than the tolerance apart).
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    queries = workspace.query_xy_m
    surface = IncrementalNaturalNeighbour(queries, padding, np.zeros(len(padding)))
    rng = np.random.default_rng(21)
    on_query = rng.choice(len(queries), size=12, replace=False)
    sites = list(rng.uniform(size=(20, 2)) * workspace.high_xy_m)
    sites += [queries[q] for q in on_query[:8]]
    sites += [queries[q] + [0.6e-9, 0.0] for q in on_query[8:]]
    sites += [queries[q] - [0.5e-9, 0.0] for q in on_query[8:]]
    order = rng.permutation(len(sites) - 4)  # the nearer contacts come last
    sites = np.array([sites[k] for k in order] + sites[-4:])
    heights = rng.uniform(0.0, 0.04, size=len(sites))
    predicted = surface.values_with(sites[0], heights[0]).copy()
    assert np.all(surface.values == 0.0)
    for k, (site, height) in enumerate(zip(sites, heights, strict=True)):
        surface.add(site, height)
        if k == 0:
            np.testing.assert_array_equal(surface.values, predicted)
    full = natural_neighbour(np.vstack([padding, sites]), np.concatenate([np.zeros(len(padding)), heights]), queries)
    np.testing.assert_allclose(surface.values, full, atol=1e-12)
    exactly_at = [int(np.flatnonzero(order == 20 + i)[0]) for i in range(8)]
    np.testing.assert_array_equal(surface.values[on_query[:8]], heights[exactly_at])
    np.testing.assert_array_equal(surface.values[on_query[8:]], heights[-4:])
    surface.reset()
    assert np.all(surface.values == 0.0)


@pytest.fixture
def rebuilds(monkeypatch):
    """The number of sites at each qhull rebuild of an incremental surface (its fallback), in order."""
    calls = []
    rebuilt = IncrementalNaturalNeighbour._rebuilt

    def counted(self, old):
        calls.append(len(self._xy))
        return rebuilt(self, old)

    monkeypatch.setattr(IncrementalNaturalNeighbour, "_rebuilt", counted)
    return calls


def _hard_sites(rng, workspace, prior_xy):
    """Sites (n, 2) that are hard on a triangulation, shuffled: random ones; a grid that shares the
    table prior's coordinates (every cell co-circular with its neighbours and the prior); a ring of
    co-circular points; points 2e-9 to 1e-7 m from earlier sites (just beyond the duplicate
    tolerance); points 1e-7 m inside the prior's hull."""
    high = workspace.high_xy_m
    random_sites = rng.uniform(size=(60, 2)) * high
    inner_x = np.unique(prior_xy[:, 0])[1:-1]
    inner_y = np.unique(prior_xy[:, 1])[1:-1]
    grid = np.column_stack([g.ravel() for g in np.meshgrid(inner_x, inner_y, indexing="ij")])
    angles = np.arange(12) * (2.0 * np.pi / 12)
    ring = 0.5 * high + 0.02 * np.column_stack([np.cos(angles), np.sin(angles)])
    directions = rng.uniform(0.0, 2.0 * np.pi, size=10)
    distances = np.geomspace(2.0 * DUPLICATE_TOLERANCE_M, 1e-7, 10)
    near_sites = random_sites[:10] + distances[:, None] * np.column_stack([np.cos(directions), np.sin(directions)])
    low_hull, high_hull = prior_xy.min(axis=0), prior_xy.max(axis=0)
    along = low_hull + rng.uniform(0.1, 0.9, size=(4, 2)) * (high_hull - low_hull)
    along[:2, 1] = low_hull[1] + 1e-7  # above the bottom edge
    along[2:, 0] = high_hull[0] - 1e-7  # left of the right edge
    near_hull = along
    # The near sites come after the random ones they are near, wherever the shuffle puts the rest.
    others = np.vstack([grid, ring, near_hull])
    mixed = np.vstack([random_sites, others])[rng.permutation(len(random_sites) + len(others))]
    return np.vstack([mixed, near_sites, grid[:3] + 1e-13])


def _assert_valid_delaunay(geometry):
    """A triangulation of the sites' hull, counter-clockwise, with consistent neighbours and empty circumcircles."""
    points, simplices, neighbours = geometry.points, geometry.simplices, geometry.neighbours
    a, b, c = (points[simplices[:, k]] for k in range(3))
    doubled_area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    assert np.all(doubled_area > 0.0)
    used = np.unique(simplices)
    assert len(used) == len(merge_duplicates(points, np.zeros(len(points)))[0])  # every site a vertex
    np.testing.assert_allclose(0.5 * doubled_area.sum(), ConvexHull(points).volume, rtol=1e-12)
    for triangle, row in enumerate(neighbours):
        for k, neighbour in enumerate(row):
            if neighbour >= 0:
                assert list(neighbours[neighbour]).count(triangle) == 1
                edge = {simplices[triangle, (k + 1) % 3], simplices[triangle, (k + 2) % 3]}
                assert edge <= set(simplices[neighbour])
    distance = np.linalg.norm(points[simplices] - geometry.centres[:, None], axis=2)
    np.testing.assert_allclose(distance, np.repeat(geometry.radii[:, None], 3, axis=1), rtol=1e-9)
    squared = ((points[:, None, :] - geometry.centres[None]) ** 2).sum(axis=2)
    is_vertex = np.any(np.arange(len(points))[:, None, None] == simplices[None], axis=2)
    assert not np.any((squared < geometry.radii[None] ** 2 * (1.0 - 1e-9)) & ~is_vertex)


@pytest.mark.parametrize("seed", [7, 8])
def test_bowyer_watson_insertions_equal_full_recomputation_on_hard_sites(seed, rebuilds):
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    surface = IncrementalNaturalNeighbour(workspace.query_xy_m, padding, np.zeros(len(padding)))
    rng = np.random.default_rng(seed)
    sites = _hard_sites(rng, workspace, padding)
    heights = rng.uniform(0.0, 0.04, size=len(sites))
    checkpoints = {10, 40, 80, len(sites) - 14, len(sites) - 4, len(sites) - 1}
    for k in range(len(sites)):
        surface.add(sites[k], heights[k])
        if k in checkpoints:
            full = natural_neighbour(
                np.vstack([padding, sites[: k + 1]]),
                np.concatenate([np.zeros(len(padding)), heights[: k + 1]]),
                workspace.query_xy_m,
            )
            np.testing.assert_allclose(surface.values, full, atol=1e-12, rtol=0)
            _assert_valid_delaunay(surface._geometry)
    assert rebuilds == []  # Bowyer-Watson took every one of them, not the fallback


def test_bowyer_watson_gives_qhulls_triangles_in_general_position(rebuilds):
    rng = np.random.default_rng(9)
    corners = np.array([[-0.01, -0.01], [0.11, -0.01], [0.11, 0.11], [-0.01, 0.11]])
    base = np.vstack([corners + rng.uniform(-1e-3, 1e-3, size=(4, 2)), rng.uniform(0.0, 0.1, size=(10, 2))])
    axis = np.linspace(0.0, 0.1, 12)
    queries = np.column_stack([g.ravel() for g in np.meshgrid(axis, axis, indexing="ij")])
    surface = IncrementalNaturalNeighbour(queries, base, rng.normal(size=len(base)))
    sites = rng.uniform(0.0, 0.1, size=(150, 2))
    for k, site in enumerate(sites):
        surface.add(site, float(rng.normal()))
        if k in (0, 1, 5, 30, 149):
            all_sites = np.vstack([base, sites[: k + 1]])
            qhull = _TriangulationGeometry.of_delaunay(Delaunay(all_sites))
            inserted_order, qhull_order = np.argsort(surface._geometry.keys()), np.argsort(qhull.keys())
            np.testing.assert_array_equal(surface._geometry.keys()[inserted_order], qhull.keys()[qhull_order])
            # The same circles to the bit, so the two paths differ only in the order of their sums.
            np.testing.assert_array_equal(surface._geometry.centres[inserted_order], qhull.centres[qhull_order])
            np.testing.assert_array_equal(surface._geometry.radii[inserted_order], qhull.radii[qhull_order])
            _assert_valid_delaunay(surface._geometry)
    assert rebuilds == []


def test_sites_bowyer_watson_cannot_take_fall_back_to_qhull_with_the_same_values(rebuilds):
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    surface = IncrementalNaturalNeighbour(workspace.query_xy_m, padding, np.zeros(len(padding)))
    rng = np.random.default_rng(10)
    low, high = padding.min(axis=0), padding.max(axis=0)
    inside = rng.uniform(size=(20, 2)) * workspace.high_xy_m
    # On the hull's bottom edge, 1e-13 m inside its right edge (a fan triangle too thin to trust),
    # and outside the hull: each one a rebuild.
    awkward = np.array([[0.3 * high[0], low[1]], [high[0] - 1e-13, 0.6 * high[1]], [low[0] - 0.002, 0.05]])
    sites = np.vstack([inside[:10], awkward[:1], inside[10:15], awkward[1:], inside[15:]])
    heights = rng.uniform(0.0, 0.04, size=len(sites))
    for k in range(len(sites)):
        surface.add(sites[k], heights[k])
        full = natural_neighbour(
            np.vstack([padding, sites[: k + 1]]),
            np.concatenate([np.zeros(len(padding)), heights[: k + 1]]),
            workspace.query_xy_m,
        )
        np.testing.assert_allclose(surface.values, full, atol=1e-12, rtol=0)
    assert rebuilds == [len(padding) + 11, len(padding) + 17, len(padding) + 18]
    _assert_valid_delaunay(surface._geometry)


def test_the_qhull_fallback_alone_gives_the_values_of_bowyer_watson(monkeypatch):
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    rng = np.random.default_rng(11)
    sites = _hard_sites(rng, workspace, padding)
    heights = rng.uniform(0.0, 0.04, size=len(sites))
    bowyer_watson = IncrementalNaturalNeighbour(workspace.query_xy_m, padding, np.zeros(len(padding)))
    for site, height in zip(sites, heights, strict=True):
        bowyer_watson.add(site, height)
    monkeypatch.setattr(_TriangulationGeometry, "inserted", lambda self, points: None)
    rebuilt = IncrementalNaturalNeighbour(workspace.query_xy_m, padding, np.zeros(len(padding)))
    for site, height in zip(sites, heights, strict=True):
        rebuilt.add(site, height)
    np.testing.assert_allclose(rebuilt.values, bowyer_watson.values, atol=1e-12, rtol=0)


@pytest.fixture
def qhull_fallbacks(monkeypatch):
    """How often natural_neighbour's insertion into its base sites failed and qhull triangulated instead."""
    calls = []
    inserted = reconstruction._inserted_into_base

    def counted(xy, base_sites):
        geometry = inserted(xy, base_sites)
        calls.append(geometry is None)
        return geometry

    monkeypatch.setattr(reconstruction, "_inserted_into_base", counted)
    return calls


@pytest.mark.parametrize("seed", [7, 8])
def test_sites_inserted_into_the_base_give_qhulls_triangles_and_values(seed, qhull_fallbacks):
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    rng = np.random.default_rng(seed)
    sites = np.vstack([padding, _hard_sites(rng, workspace, padding)])
    heights = np.concatenate([np.zeros(len(padding)), rng.uniform(0.0, 0.04, size=len(sites) - len(padding))])
    inserted = natural_neighbour(sites, heights, workspace.query_xy_m, base_sites=len(padding))
    np.testing.assert_allclose(inserted, natural_neighbour(sites, heights, workspace.query_xy_m), atol=1e-12, rtol=0)
    assert qhull_fallbacks == [False]
    merged, _ = merge_duplicates(sites, heights)
    geometry = _inserted_into_base(merged, len(padding))
    _assert_valid_delaunay(geometry)
    assert len(geometry.hull_edges()) == len(padding)  # the prior's rectangle, every site of it a hull vertex


def test_sites_in_general_position_inserted_into_the_base_give_qhulls_triangles_to_the_bit():
    rng = np.random.default_rng(14)
    corners = np.array([[-0.01, -0.01], [0.11, -0.01], [0.11, 0.11], [-0.01, 0.11]])
    base = np.vstack([corners + rng.uniform(-1e-3, 1e-3, size=(4, 2)), rng.uniform(0.0, 0.1, size=(10, 2))])
    # Sites one beside the other, as a scan's contacts come, and a few jumps across the square.
    path = np.cumsum(rng.normal(0.0, 0.003, size=(400, 2)), axis=0) % 0.1
    sites = np.vstack([base, path, rng.uniform(0.0, 0.1, size=(20, 2))])
    geometry = _inserted_into_base(sites, len(base))
    qhull = _TriangulationGeometry.of_delaunay(Delaunay(sites))
    inserted_order, qhull_order = np.argsort(geometry.keys()), np.argsort(qhull.keys())
    np.testing.assert_array_equal(geometry.keys()[inserted_order], qhull.keys()[qhull_order])
    np.testing.assert_array_equal(geometry.centres[inserted_order], qhull.centres[qhull_order])
    np.testing.assert_array_equal(geometry.radii[inserted_order], qhull.radii[qhull_order])
    _assert_valid_delaunay(geometry)


def test_sites_outside_the_base_fall_back_to_qhull_with_the_same_values(qhull_fallbacks):
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    rng = np.random.default_rng(15)
    inside = rng.uniform(size=(30, 2)) * workspace.high_xy_m
    outside = np.array([[padding[:, 0].min() - 0.002, 0.05]])
    sites = np.vstack([padding, inside[:20], outside, inside[20:]])
    heights = np.concatenate([np.zeros(len(padding)), rng.uniform(0.0, 0.04, size=31)])
    queries = workspace.query_xy_m
    np.testing.assert_array_equal(
        natural_neighbour(sites, heights, queries, base_sites=len(padding)), natural_neighbour(sites, heights, queries)
    )
    assert qhull_fallbacks == [True]


def test_base_sites_must_be_a_count_of_the_sites_given():
    xy, z, queries = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.zeros(3), np.array([[0.2, 0.2]])
    for bad in (-1, 4, 1.5, True, "3"):
        with pytest.raises(ValueError, match=r"base_sites must be an integer in \[0, 3\]"):
            natural_neighbour(xy, z, queries, base_sites=bad)


def test_insertions_leave_the_shared_base_state_and_values_with_leaves_the_surface_unchanged():
    workspace = Workspace()
    padding = table_prior_xy_m(workspace)
    surface = IncrementalNaturalNeighbour(workspace.query_xy_m, padding, np.zeros(len(padding)))
    other = IncrementalNaturalNeighbour(workspace.query_xy_m, padding, np.zeros(len(padding)))
    base_geometry = other._geometry
    base_arrays = [base_geometry.simplices.copy(), base_geometry.neighbours.copy(), base_geometry.centres.copy()]
    rng = np.random.default_rng(12)
    sites = rng.uniform(size=(30, 2)) * workspace.high_xy_m
    for site in sites[:20]:
        surface.add(site, 0.01)
    before, geometry = surface.values.copy(), surface._geometry
    predicted = surface.values_with(sites[20], 0.02).copy()
    assert surface._geometry is geometry
    np.testing.assert_array_equal(surface.values, before)
    surface.add(sites[20], 0.02)
    np.testing.assert_array_equal(surface.values, predicted)
    surface.reset()
    assert surface._geometry is base_geometry
    for array, saved in zip(
        [base_geometry.simplices, base_geometry.neighbours, base_geometry.centres], base_arrays, strict=True
    ):
        np.testing.assert_array_equal(array, saved)
    np.testing.assert_array_equal(surface.values, other.values)


def test_rmse_in_millimetres():
    assert rmse_mm(np.full(4, 0.003), np.zeros(4)) == pytest.approx(3.0)
    assert rmse_mm(np.zeros(4), np.zeros(4)) == 0.0
