"""The GP agents' border prior: the table-height sites the env's reconstruction is padded with."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from agents.gp import HoldoutCV, squared_loss
from agents.gpr import GP_PRIOR_SITES_PER_SIDE
from tactile_env.observation import build_observation
from tactile_env.surface_estimate import table_prior_xy_m
from tactile_env.workspace import Workspace

WORKSPACE = Workspace()
BOX_M = (0.04, 0.09, 0.03, 0.07)  # x0, x1, y0, y1 of a 30 mm box on the table


def box_height_m(xy_m: np.ndarray) -> float:
    x0, x1, y0, y1 = BOX_M
    return 0.03 if x0 <= xy_m[0] <= x1 and y0 <= xy_m[1] <= y1 else 0.0


def explore(agent: agents.Agent, n_contacts: int) -> np.ndarray:
    """The agent's waypoints (n_contacts, 2) [m] on the box, contacts at the waypoints."""
    agent.reset()
    contacts = np.zeros((0, 3))
    for _ in range(n_contacts):
        action, _ = agent.predict(build_observation(contacts, WORKSPACE, 150))
        xy_m = WORKSPACE.action_to_xy_m(action)
        contacts = np.vstack([contacts, [xy_m[0], xy_m[1], box_height_m(xy_m)]])
    return contacts[:, :2]


def on_border(xy_m: np.ndarray, tolerance_m: float = 1e-4) -> np.ndarray:
    return np.any((xy_m <= tolerance_m) | (xy_m >= WORKSPACE.high_xy_m - tolerance_m), axis=1)


@pytest.mark.parametrize("name", ["gpr", "gpc"])
def test_the_prior_sites_are_the_reconstructions_rectangle_at_table_height(name: str) -> None:
    agent = agents.make(name, WORKSPACE, seed=0)
    explore(agent, 8)
    expected = table_prior_xy_m(WORKSPACE, per_side=GP_PRIOR_SITES_PER_SIDE)
    np.testing.assert_array_equal(agent.gp_.eigen.x_m[: len(expected)], expected)
    assert len(agent.gp_.eigen.x_m) == len(expected) + 7  # the 8th decision saw 7 contacts
    # the same rectangle as the env's 16 sites: 5 mm outside the workspace
    env_sites = table_prior_xy_m(WORKSPACE)
    np.testing.assert_allclose(expected.min(axis=0), env_sites.min(axis=0))
    np.testing.assert_allclose(expected.max(axis=0), env_sites.max(axis=0))


def test_without_the_prior_the_gp_sees_the_contacts_only() -> None:
    agent = agents.make("gpr", WORKSPACE, seed=0, preset="no_border_prior")
    assert agent.border_prior is False
    explore(agent, 8)
    assert len(agent.gp_.eigen.x_m) == 7


@pytest.mark.parametrize("name", ["gpr", "gpc"])
def test_the_prior_keeps_the_waypoints_off_the_border(name: str) -> None:
    with_prior = explore(agents.make(name, WORKSPACE, seed=1), 40)
    without = explore(agents.make(name, WORKSPACE, seed=1, border_prior=False), 40)
    # the first two are uniform random in both
    assert on_border(with_prior[2:]).mean() < 0.05
    assert on_border(without[2:]).mean() > 0.15


def test_prior_rows_are_never_held_out() -> None:
    rng = np.random.default_rng(0)
    n_prior, n_contacts = 30, 20
    x_m = rng.uniform(0.0, 0.1, size=(n_prior + n_contacts, 2))
    # prior targets far from the contacts': a validation on them would show in the loss's targets
    z = np.concatenate([np.full(n_prior, 1e3), rng.normal(0.0, 0.01, n_contacts)])[:, None]
    seen: list[float] = []

    def recording_loss(targets: np.ndarray, predictions: np.ndarray) -> np.ndarray:
        seen.append(float(np.max(np.abs(targets))))
        return squared_loss(targets, predictions)

    HoldoutCV().select(x_m, [z], [recording_loss], np.random.default_rng(5), n_prior)
    assert seen and max(seen) < 1.0
    # the splits are those the contacts alone would draw: the rng moves the same
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    HoldoutCV().select(x_m, [z], [squared_loss], rng_a, n_prior)
    HoldoutCV().select(x_m[n_prior:], [z[n_prior:]], [squared_loss], rng_b)
    assert rng_a.integers(1 << 30) == rng_b.integers(1 << 30)


def test_too_few_contacts_fall_back_whatever_the_prior_size() -> None:
    x_m = np.random.default_rng(0).uniform(0.0, 0.1, size=(80, 2))
    z = np.zeros((80, 1))
    cv = HoldoutCV()
    [(eigen, ratio)] = cv.select(x_m, [z], [squared_loss], np.random.default_rng(0), n_prior=77)
    assert eigen.length_scale_m == cv.fallback_length_scale_m
    assert ratio == cv.fallback_noise_ratio


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_border_prior_must_be_a_bool(value: object) -> None:
    with pytest.raises(TypeError, match="border_prior must be True or False"):
        agents.make("gpc", WORKSPACE, border_prior=value)
