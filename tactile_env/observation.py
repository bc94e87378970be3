"""The observation of TactileExplore-v0: its layout, how it is built, how contacts are read back.

The env builds every observation with :func:`build_observation`, and agents import this module
(never the simulator) to decode them, so the layout lives in one place; tests and benchmarks
that feed agents without an env build their observations with the same function.

Keys:
    contacts      float32 (3 * max_contacts,) in [-1, 1]: the (max_contacts, 3) table of the
                  contacts so far, flattened row by row (SB3 wants flat vectors beside images);
                  row k is contact k: x, y in action units (the workspace rectangle mapped
                  linearly onto [-1, 1]^2), z as 2 * z / height_m - 1. Rows >= n are zero.
    contact_mask  float32 (max_contacts,): 1.0 for the rows that hold a contact, else 0.0.
    maps          uint8 (2, N, N), N = workspace.query_grid_n, channel-first:
                  [0] the current reconstruction on the query grid, 255 * z / height_m;
                  [1] 255 in the query cells nearest to a contact's (x, y), else 0.
                  Index [c, i, j] is the query point (x_i, y_j).
    budget_left   float32 (1,): fraction of the contact budget still to spend, in [0, 1].
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from gymnasium import spaces

from tactile_env.workspace import Workspace


def observation_space(workspace: Workspace, max_contacts: int) -> spaces.Dict:
    """The Dict space described in the module docstring.

    Args:
        workspace: the workspace (its query grid sets the maps' size).
        max_contacts: the rows of ``contacts`` and ``contact_mask``.

    Returns:
        The observation space.
    """
    n = workspace.query_grid_n
    return spaces.Dict(
        {
            "contacts": spaces.Box(-1.0, 1.0, shape=(3 * max_contacts,), dtype=np.float32),
            "contact_mask": spaces.Box(0.0, 1.0, shape=(max_contacts,), dtype=np.float32),
            "maps": spaces.Box(0, 255, shape=(2, n, n), dtype=np.uint8),
            "budget_left": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
        }
    )


def build_observation(
    contacts_m: np.ndarray,
    workspace: Workspace,
    max_contacts: int,
    reconstruction_m: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The observation of an episode with ``contacts_m`` so far, as the module docstring lays it out.

    Args:
        contacts_m: the contacts so far, shape (n, 3) [m], n <= ``max_contacts`` (an empty
            sequence for none).
        workspace: the workspace; its query grid is the maps' grid.
        max_contacts: the episode's contact budget.
        reconstruction_m: the current surface estimate on the query grid, shape (N * N,) [m],
            x-major (:attr:`tactile_env.surface_estimate.SurfaceEstimate.values_m`); None for the
            flat table, the estimate before any contact (for callers without an estimate, such as
            tests of agents that decode only the contacts).
    """
    contacts_m = np.reshape(np.asarray(contacts_m, dtype=float), (-1, 3))
    contacts, mask = encode_contacts(contacts_m, workspace, max_contacts)
    n = workspace.query_grid_n
    maps = np.zeros((2, n, n), dtype=np.uint8)
    if reconstruction_m is not None:
        height = np.clip(reconstruction_m / workspace.height_m, 0.0, 1.0)
        maps[0] = np.rint(255.0 * height).reshape(n, n).astype(np.uint8)
    maps[1].flat[nearest_query_indices(contacts_m[:, :2], workspace)] = 255
    budget = np.array([1.0 - len(contacts_m) / max_contacts], dtype=np.float32)
    return {"contacts": contacts, "contact_mask": mask, "maps": maps, "budget_left": budget}


def nearest_query_indices(xy_m: np.ndarray, workspace: Workspace) -> np.ndarray:
    """The query point nearest to each point.

    Args:
        xy_m: the points (k, 2) [m].
        workspace: the workspace whose query grid is searched.

    Returns:
        The index (x-major, i * N + j) of each one's nearest query point, (k,).
    """
    n = workspace.query_grid_n
    i = np.clip(np.rint(xy_m[:, 0] / workspace.size_x_m * (n - 1)), 0, n - 1).astype(np.int64)
    j = np.clip(np.rint(xy_m[:, 1] / workspace.size_y_m * (n - 1)), 0, n - 1).astype(np.int64)
    return i * n + j


def encode_contacts(contacts_m: np.ndarray, workspace: Workspace, max_contacts: int) -> tuple[np.ndarray, np.ndarray]:
    """The padded ``contacts`` and ``contact_mask`` entries of the observation.

    Args:
        contacts_m: the contacts (n, 3) [m].
        workspace: the workspace the contacts are normalised by.
        max_contacts: the rows of the entries.

    Returns:
        ``contacts`` (max_contacts * 3,) and ``contact_mask`` (max_contacts,), float32.
    """
    n = len(contacts_m)
    encoded = np.zeros((max_contacts, 3), dtype=np.float32)
    mask = np.zeros(max_contacts, dtype=np.float32)
    if n:
        encoded[:n, :2] = workspace.xy_m_to_action(contacts_m[:, :2])
        encoded[:n, 2] = 2.0 * contacts_m[:, 2] / workspace.height_m - 1.0
        np.clip(encoded, -1.0, 1.0, out=encoded)
        mask[:n] = 1.0
    return encoded.ravel(), mask


def decode_contacts(obs: Mapping[str, np.ndarray], workspace: Workspace) -> np.ndarray:
    """The contacts held in one (unbatched) observation.

    Args:
        obs: the observation.
        workspace: the workspace the contacts were normalised by.

    Returns:
        The contacts, (n_contacts, 3) [m].
    """
    mask = np.asarray(obs["contact_mask"]) > 0.5
    rows = np.asarray(obs["contacts"], dtype=float).reshape(-1, 3)[mask]
    xy_m = workspace.action_to_xy_m(rows[:, :2])
    z_m = (rows[:, 2] + 1.0) * 0.5 * workspace.height_m
    return np.column_stack([xy_m, z_m])
