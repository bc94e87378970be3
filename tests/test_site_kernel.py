"""The compiled near-site lookups (tactile_env/site_kernel.py) against testing every pair."""

import numpy as np
from scipy.spatial import cKDTree

from tactile_env.site_kernel import pairs_within, site_under_queries


def _order(xy):
    return np.argsort(xy[:, 0], kind="stable")


def test_pairs_within_are_the_pairs_of_ckdtree_query_pairs():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0.0, 0.1, size=(500, 2))
    assert len(pairs_within(xy, _order(xy), 1e-9)) == 0
    # Exact duplicates (a chain of three), a pair 0.5e-9 apart, one about 0.92e-9 apart, one 1.5e-9.
    xy[10] = xy[11] = xy[12]
    xy[17] = xy[400] + 0.5e-9
    xy[20] = xy[21] + 1e-9 * np.array([0.6, 0.7])
    xy[30] = xy[31] + np.array([1.5e-9, 0.0])
    # Same x, far apart in y: the sweep must not stop at x alone.
    xy[40:43, 0] = 0.05
    found = {tuple(pair) for pair in pairs_within(xy, _order(xy), 1e-9).tolist()}
    expected = {tuple(pair) for pair in cKDTree(xy).query_pairs(1e-9, output_type="ndarray").tolist()}
    assert found == expected == {(10, 11), (10, 12), (11, 12), (17, 400), (20, 21)}


def test_site_under_queries_is_the_nearest_site_within_the_tolerance_and_reports_ties():
    rng = np.random.default_rng(1)
    sites = rng.uniform(0.0, 0.1, size=(300, 2))
    queries = np.vstack([rng.uniform(0.0, 0.1, size=(200, 2)), sites[:50] + 0.3e-9, sites[50:60]])
    order = _order(sites)
    unique, on_site, nearest = site_under_queries(sites, order, sites[order, 0].copy(), queries, 1e-9)
    distance = np.sqrt(((sites[None, :, :] - queries[:, None, :]) ** 2).sum(axis=2))
    expected_on = distance.min(axis=1) <= 1e-9
    assert unique
    np.testing.assert_array_equal(on_site, expected_on)
    np.testing.assert_array_equal(nearest[expected_on], distance.argmin(axis=1)[expected_on])
    assert expected_on.sum() == 60
    # Two sites equally near one query: the lookup says so, for the exact rule to decide.
    twins = np.array([[0.05, 0.05 + 0.5e-9], [0.05, 0.05 - 0.5e-9], [0.01, 0.01]])
    twin_order = _order(twins)
    unique, _, _ = site_under_queries(twins, twin_order, twins[twin_order, 0].copy(), np.array([[0.05, 0.05]]), 1e-9)
    assert not unique
