"""The ``authors_code`` preset of gpc against the authors' released MATLAB code (commit cfe7520)."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.gpc import authors_confidence, authors_start_band
from tactile_env.observation import build_observation
from tactile_env.surface_estimate import table_prior_xy_m
from tactile_env.workspace import Workspace

WORKSPACE = Workspace()
N_POINTS = 80  # nPoints of surfaceModelRandom.m
FIRST_BIN_THRESHOLD = 15  # surfaceModelActiveGP.m


def authors_n_bins(n_contacts: int) -> int:
    """``updateNBins`` of @surfaceModelActiveGP/updateModel.m, on a list that holds the padding too."""
    length = (4 * N_POINTS - 4) + n_contacts  # addPaddingPoints puts 4 nPoints - 4 points first
    n_bins = 1  # the k = 1 branch keeps nBins = 1
    for k, bins in ((2, 3), (3, 6), (4, 9), (5, 12)):
        if length > FIRST_BIN_THRESHOLD * k + (N_POINTS * 4 - 2):
            n_bins = bins
    return n_bins


def test_the_class_schedule_is_the_authors_nbins_plus_one() -> None:
    agent = agents.make("gpc", WORKSPACE, preset="authors_code")
    for n in range(0, 201):
        # binContacts.m cuts the height range into nBins + 1 bands: binary from the start
        assert agent.n_classes(n) == authors_n_bins(n) + 1, n
    # the table of the module: 2 up to 32 contacts, 4 for 33-47, 7, 10, then 13 from 78 on
    assert [agent.n_classes(n) for n in (32, 33, 47, 48, 62, 63, 77, 78)] == [2, 4, 4, 7, 7, 10, 10, 13]


def test_start_band_follows_update_nbins() -> None:
    assert [authors_start_band(n_bins) for n_bins in (1, 3, 6, 9, 12)] == [0, 1, 2, 2, 2]


def test_authors_confidence_is_one_minus_the_largest_min_max_uncertainty() -> None:
    # 4 classes (nBins = 3, startBin 2): columns for bands 0..3; P_c reads bands 1 and 2 only
    scores = np.array(
        [
            [1.0, -1.0, -0.5, -1.0],
            [0.0, 0.2, -1.0, -0.1],
            [-1.0, 0.6, 0.0, 0.3],
            [-0.5, -0.2, 0.5, 0.9],
        ]
    )
    bands = np.array([0, 1, 2, 3])
    magnitude = np.abs(scores[:, 1:3])
    normalised = (magnitude - magnitude.min(axis=0)) / (magnitude.max(axis=0) - magnitude.min(axis=0))
    expected = 1.0 - np.max(1.0 - normalised, axis=1)
    np.testing.assert_allclose(authors_confidence(scores, bands, 4), expected)
    # a row where band 1's score crosses zero is the least confident
    assert np.argmin(authors_confidence(scores, bands, 4)) in (0, 1, 2)


def test_binary_authors_confidence_is_the_min_max_magnitude_of_the_one_column() -> None:
    scores = np.array([[0.8, -0.8], [0.1, -0.1], [-0.4, 0.4]])
    np.testing.assert_allclose(authors_confidence(scores, np.array([0, 1]), 2), [1.0, 0.0, 3.0 / 7.0])


def test_the_first_waypoint_is_the_centre_then_the_model_decides() -> None:
    agent = agents.make("gpc", WORKSPACE, preset="authors_code", seed=0)
    agent.reset()
    action, _ = agent.predict(build_observation(np.zeros((0, 3)), WORKSPACE, 150))
    np.testing.assert_allclose(WORKSPACE.action_to_xy_m(action), 0.5 * WORKSPACE.high_xy_m, atol=1e-6)
    agent.predict(build_observation(np.array([[0.065, 0.05, 0.02]]), WORKSPACE, 150))
    # one contact plus the 316 border sites of addPaddingPoints: a binary classifier already
    assert len(agent.gp_.eigen.x_m) == 316 + 1
    assert agent.classifier_ is not None and list(agent.classes_) == [0, 1]
    expected = table_prior_xy_m(WORKSPACE, per_side=79)
    np.testing.assert_array_equal(agent.gp_.eigen.x_m[:316], expected)


def test_the_preset_holds_out_one_split_of_a_tenth() -> None:
    agent = agents.make("gpc", WORKSPACE, preset="authors_code")
    assert (agent.model_selection.n_splits, agent.model_selection.validation_fraction) == (1, 0.1)
    assert (agent.alpha, agent.variance_scaling) == (0.025, "min_max")


@pytest.mark.parametrize(
    ("parameter", "value", "message"),
    [
        ("first_waypoint", "corner", "first_waypoint must be one of"),
        ("variance_scaling", "log", "variance_scaling must be one of"),
        ("border_prior_sites_per_side", 0, "border_prior_sites_per_side must be a positive integer"),
    ],
)
def test_bad_preset_parameters_are_refused(parameter: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        agents.make("gpc", WORKSPACE, **{parameter: value})
