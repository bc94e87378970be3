"""The observation on known answers: what each key holds for given contacts and a given reconstruction."""

import numpy as np

from tactile_env.observation import build_observation, decode_contacts, observation_space
from tactile_env.workspace import Workspace

WORKSPACE = Workspace()


def test_the_observation_holds_the_contacts_their_cells_the_reconstruction_and_the_budget():
    contacts_m = np.array([[0.0, 0.0, 0.0], [WORKSPACE.size_x_m, WORKSPACE.size_y_m, 0.03], [0.065, 0.05, 0.06]])
    n = WORKSPACE.query_grid_n
    reconstruction_m = np.full(n * n, 0.5 * WORKSPACE.height_m)
    reconstruction_m[0] = 2.0 * WORKSPACE.height_m  # above the workspace: clipped to 255
    obs = build_observation(contacts_m, WORKSPACE, 10, reconstruction_m)
    assert observation_space(WORKSPACE, 10).contains(obs)
    np.testing.assert_allclose(decode_contacts(obs, WORKSPACE), contacts_m, atol=1e-6)
    np.testing.assert_array_equal(obs["contact_mask"], [1.0] * 3 + [0.0] * 7)
    assert obs["maps"][0, 0, 0] == 255 and np.all(obs["maps"][0].ravel()[1:] == 128)
    # the cells nearest to the contacts: the two corners and the centre (x 39.5 -> 40, y 39.5 -> 40)
    assert sorted(zip(*np.nonzero(obs["maps"][1]), strict=True)) == [(0, 0), (40, 40), (n - 1, n - 1)]
    assert set(np.unique(obs["maps"][1])) == {0, 255}
    np.testing.assert_allclose(obs["budget_left"], [0.7])


def test_without_a_reconstruction_the_map_is_the_flat_table():
    obs = build_observation([], WORKSPACE, 5)
    assert observation_space(WORKSPACE, 5).contains(obs)
    assert not obs["maps"].any() and not obs["contact_mask"].any()
    np.testing.assert_array_equal(obs["budget_left"], [1.0])
