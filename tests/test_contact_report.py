"""contact_report: the touched surface point, or the fingertip position that forward kinematics give."""

from __future__ import annotations

import numpy as np
import pytest

from tactile_env.env import TactileExploreEnv


@pytest.fixture(scope="module")
def envs():
    made = {
        report: TactileExploreEnv(object="block", max_contacts=6, contact_report=report, ground_truth_spacing_m=0.01)
        for report in ("surface", "fingertip")
    }
    yield made
    for env in made.values():
        env.close()


def test_fingertip_contacts_lie_at_the_waypoint_and_surface_ones_may_not(envs) -> None:
    infos = {}
    for report, env in envs.items():
        env.reset(seed=0)
        actions = [np.array([-1.0, -1.0]), np.array([0.0, 0.0]), np.array([0.3, -0.2])]
        infos[report] = [env.step(action.astype(np.float32))[4] for action in actions]
    for info in infos["fingertip"]:
        np.testing.assert_allclose(info["contact_m"][:2], info["waypoint_m"], atol=1e-12)
    # the same taps: the heights agree within the pad's press depth
    for surface, fingertip in zip(infos["surface"], infos["fingertip"], strict=True):
        assert abs(surface["contact"][2] - fingertip["contact"][2]) < 0.0035


def test_the_benchmark_is_scanned_the_way_contacts_are_reported(envs) -> None:
    truths = {}
    for report, env in envs.items():
        env.reset(seed=0)
        truths[report] = env.unwrapped.truth
    assert not np.array_equal(truths["surface"].surface_m, truths["fingertip"].surface_m)
    nodes = truths["fingertip"].grid_contacts_m[:, :2]
    assert np.all((nodes >= 0.0) & (nodes <= envs["fingertip"].workspace.high_xy_m + 1e-12))


def test_an_unknown_contact_report_is_refused() -> None:
    with pytest.raises(ValueError, match="contact_report must be one of"):
        TactileExploreEnv(contact_report="kinematics")
