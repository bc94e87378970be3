"""The surface estimate on known answers: its table prior, score and reward; what-if queries that touch nothing."""

import math

import numpy as np
import pytest
from scipy.spatial import Delaunay

from tactile_env.reconstruction import rmse_mm
from tactile_env.surface_estimate import (
    TABLE_PRIOR_MARGIN_M,
    SurfaceEstimate,
    reconstruct_m,
    table_prior_xy_m,
)
from tactile_env.workspace import Workspace

WORKSPACE = Workspace()


def _contacts_m(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(size=(n, 2)) * WORKSPACE.high_xy_m, rng.uniform(0.0, 0.04, n)])


def _ramp_m() -> np.ndarray:
    """A benchmark surface: a ramp rising along x, 0 to 30 mm."""
    return 0.03 * WORKSPACE.query_xy_m[:, 0] / WORKSPACE.size_x_m


def test_the_table_prior_surrounds_the_workspace_at_the_margin():
    sites = table_prior_xy_m(WORKSPACE)
    assert sites.shape == (16, 2)
    np.testing.assert_allclose(sites.min(axis=0), WORKSPACE.low_xy_m - TABLE_PRIOR_MARGIN_M)
    np.testing.assert_allclose(sites.max(axis=0), WORKSPACE.high_xy_m + TABLE_PRIOR_MARGIN_M)
    assert np.all(Delaunay(sites).find_simplex(WORKSPACE.query_xy_m) >= 0)
    assert len(np.unique(table_prior_xy_m(WORKSPACE, per_side=19), axis=0)) == 76


def test_without_contacts_the_estimate_is_the_flat_table_and_scores_against_the_benchmark():
    estimate = SurfaceEstimate(WORKSPACE)
    assert np.all(estimate.values_m == 0.0)
    assert math.isnan(estimate.rmse_mm)  # nothing to score against yet
    estimate.benchmark_m = np.zeros(WORKSPACE.query_grid_n**2)
    assert estimate.rmse_mm == 0.0
    estimate.benchmark_m = _ramp_m()
    assert estimate.rmse_mm == pytest.approx(rmse_mm(np.zeros_like(_ramp_m()), _ramp_m()))


def test_the_reward_is_the_rmse_reduction_and_reset_keeps_the_benchmark():
    estimate = SurfaceEstimate(WORKSPACE)
    estimate.benchmark_m = _ramp_m()
    for contact_m in _contacts_m(6, seed=1):
        before_mm = estimate.rmse_mm
        reward_mm = estimate.add(contact_m)
        assert estimate.rmse_mm == rmse_mm(estimate.values_m, _ramp_m())
        assert reward_mm == before_mm - estimate.rmse_mm
    estimate.reset()
    assert np.all(estimate.values_m == 0.0)
    assert estimate.rmse_mm == rmse_mm(np.zeros_like(_ramp_m()), _ramp_m())


def test_the_incremental_estimate_equals_the_reconstruction_from_scratch():
    contacts_m = _contacts_m(12, seed=2)
    estimate = SurfaceEstimate(WORKSPACE)
    for contact_m in contacts_m:
        estimate.add(contact_m)
    np.testing.assert_allclose(estimate.values_m, reconstruct_m(WORKSPACE, contacts_m), atol=1e-12)


def test_what_if_queries_match_adding_and_leave_the_estimate_unchanged():
    contacts_m, candidates_m = _contacts_m(5, seed=3), _contacts_m(4, seed=4)
    estimate = SurfaceEstimate(WORKSPACE)
    estimate.benchmark_m = _ramp_m()
    for contact_m in contacts_m:
        estimate.add(contact_m)
    values_before, rmse_before_mm = estimate.values_m.copy(), estimate.rmse_mm
    predicted_mm = estimate.rmse_if_added_mm(candidates_m)
    predicted_values_m = estimate.values_if_added_m(candidates_m[0])
    np.testing.assert_array_equal(estimate.values_m, values_before)
    assert estimate.rmse_mm == rmse_before_mm
    for candidate_m, expected_mm in zip(candidates_m, predicted_mm, strict=True):
        added = SurfaceEstimate(WORKSPACE)
        added.benchmark_m = _ramp_m()
        for contact_m in (*contacts_m, candidate_m):
            added.add(contact_m)
        assert added.rmse_mm == pytest.approx(expected_mm, abs=1e-9)
        if candidate_m is candidates_m[0]:
            np.testing.assert_allclose(added.values_m, predicted_values_m, atol=1e-12)
    assert estimate.rmse_if_added_mm(np.zeros((0, 3))).shape == (0,)
