"""tactile_env.privileged_labels: a cell's label reads the contact a real tap at the cell gives, on the
scan nodes; the one-step gains are the env's rewards; known answers."""

import numpy as np
import pytest

from tactile_env.cells import CellGrid
from tactile_env.env import TactileExploreEnv
from tactile_env.privileged_labels import (
    PrivilegedLabels,
    cell_contacts_m,
    cell_scan_nodes,
    contact_aware_target_mm,
    local_error_mm,
    nearest_query_index,
)
from tactile_env.workspace import Workspace, scan_grid_xy_m

#: A box with vertical walls, scanned at 5 mm (567 taps instead of 2173): enough nodes beside its walls.
ENV_KWARGS = {"object": "block", "ground_truth_spacing_m": 0.005, "max_contacts": 200}


@pytest.fixture(scope="module")
def state_env():
    """An env 12 random contacts into an episode on the box (a state with error left)."""
    env = TactileExploreEnv(**ENV_KWARGS)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(12):
        env.step(rng.uniform(-1.0, 1.0, 2).astype(np.float32))
    yield env
    env.close()


def _cells_beside_walls_and_elsewhere(labels: PrivilegedLabels, rng: np.random.Generator) -> np.ndarray:
    """(a, b) of 12 cells whose scan contact lies > 1 mm from its node (the walls), and 12 others."""
    grid = labels.grid
    nodes_m = scan_grid_xy_m(grid.workspace, labels.env.truth.spacing_m)[
        cell_scan_nodes(grid, labels.env.truth.spacing_m)
    ]
    offset_m = np.linalg.norm(labels.cell_contacts_m()[..., :2] - nodes_m, axis=-1)
    walls, others = np.argwhere(offset_m > 1e-3), np.argwhere(offset_m <= 1e-3)
    assert len(walls) >= 12, "the box must have cells whose taps land on its edges"
    return np.concatenate(
        [walls[rng.choice(len(walls), 12, replace=False)], others[rng.choice(len(others), 12, replace=False)]]
    )


def test_a_label_reads_the_local_error_where_a_real_tap_at_the_cell_lands(state_env):
    labels = PrivilegedLabels(state_env, n_cells=40)
    target = labels.target_mm()
    local = local_error_mm(state_env.reconstruction_m, state_env.truth, state_env.workspace).ravel()
    cells = _cells_beside_walls_and_elsewhere(labels, np.random.default_rng(1))
    nodes_m = scan_grid_xy_m(state_env.workspace, state_env.truth.spacing_m)
    node_of = cell_scan_nodes(labels.grid, state_env.truth.spacing_m)
    tapper = TactileExploreEnv(**ENV_KWARGS)  # real taps, on an env of its own: the state stays
    tapper.reset(seed=0)
    for a, b in cells:
        _, _, _, _, info = tapper.step(tapper.xy_m_to_action(nodes_m[node_of[a, b]]))
        # the contact the label used is the one a real tap at the cell's scan node gives ...
        np.testing.assert_allclose(info["contact_m"], labels.cell_contacts_m()[a, b], rtol=0, atol=1e-5)
        # ... and the label is the local error at the query point where that real contact lies
        assert target[a, b] == np.float32(local[nearest_query_index(state_env.workspace, info["contact_m"][:2])])
    tapper.close()
    # beside the walls the landing point is not the waypoint: a label read there would differ
    at_waypoint = local[
        nearest_query_index(state_env.workspace, labels.grid.centres_xy_m[cells[:12, 0], cells[:12, 1]])
    ]
    assert np.any(np.abs(target[cells[:12, 0], cells[:12, 1]] - at_waypoint) > 1e-3)


def test_the_one_step_gain_of_a_cell_is_the_reward_of_a_tap_at_its_scan_node():
    env = TactileExploreEnv(**ENV_KWARGS)
    env.reset(seed=0)
    labels = PrivilegedLabels(env, n_cells=40)
    nodes_m = scan_grid_xy_m(env.workspace, env.truth.spacing_m)
    node_of = cell_scan_nodes(labels.grid, env.truth.spacing_m)
    cells = _cells_beside_walls_and_elsewhere(labels, np.random.default_rng(2))[::3]
    for a, b in cells:
        before = env.reconstruction_m.copy()
        gain = labels.gains_mm(np.array([[a, b]]))[0]
        np.testing.assert_array_equal(env.reconstruction_m, before)  # the what-if leaves the env alone
        _, reward, _, _, _ = env.step(env.xy_m_to_action(nodes_m[node_of[a, b]]))
        # the tap finds the touch height to 10 µm (and the action is float32): exact up to that
        assert abs(gain - reward) < 1e-4, (a, b, gain, reward)
    env.close()


def test_known_answers_of_the_labels(state_env):
    grid = CellGrid(state_env.workspace, 40)
    truth = state_env.truth
    # the benchmark surface itself has no error anywhere
    assert np.all(contact_aware_target_mm(truth.surface_m, truth, grid) == 0.0)
    # a uniform 2 mm offset has a local error of 2 mm everywhere
    np.testing.assert_allclose(contact_aware_target_mm(truth.surface_m + 0.002, truth, grid), 2.0, rtol=1e-5)
    assert cell_contacts_m(truth, grid).shape == (40, 40, 3)
    # each cell's scan node is the nearest to its waypoint: within half a spacing along x and y
    nodes_m = scan_grid_xy_m(grid.workspace, truth.spacing_m)[cell_scan_nodes(grid, truth.spacing_m)]
    assert np.all(np.abs(nodes_m - grid.centres_xy_m) <= truth.spacing_m / 2 + 1e-12)
    assert nearest_query_index(Workspace(), np.array([[0.0, 0.0], [0.130, 0.100], [1.0, -1.0]])).tolist() == [
        0,
        80 * 80 - 1,
        79 * 80,
    ]


def test_labels_need_a_reset_env_and_good_cells():
    env = TactileExploreEnv(**ENV_KWARGS)
    labels = PrivilegedLabels(env)
    with pytest.raises(RuntimeError, match="reset"):
        labels.target_mm()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(K, 2\)"):
        labels.gains_mm(np.array([1, 2]))
    with pytest.raises(ValueError, match="lie in"):
        labels.gains_mm(np.array([[0, 40]]))
    with pytest.raises(TypeError, match="TactileExplore"):
        PrivilegedLabels(env.workspace)
    env.close()
