"""Privileged labels of an env's state, for training learned explorers (and the oracle's kind of lookahead).

They read the benchmark scan (``env.truth``), which no agent may see: training reaches them
through :class:`PrivilegedLabels`, and the observation never holds them. Cells are those of a
:class:`tactile_env.cells.CellGrid`; a cell's waypoint is its centre (``CellGrid.centres_xy_m``),
the waypoint the discrete env and the distilled explorer tap.

**Where a tap at a cell lands** (:func:`cell_contacts_m`). The scan tapped every node of its grid
(2.5 mm by default) without noise, so ``truth.grid_contacts_m`` is, exactly, the contact a tap at a
node gives (taps are deterministic). A tap at a cell's waypoint is predicted by the scan's contact
at the node nearest to the waypoint (within half a scan spacing of it, 1.25 mm by default). Beside a
wall the two differ: the pad meets the edge several mm from the waypoint, and the contact lies there.

**The contact-aware target** (:func:`contact_aware_target_mm`), per cell [mm]:

- e = reconstruction - benchmark surface on the N x N query grid [mm];
- the local error is sqrt(G_sigma * e^2), the RMS of e under a Gaussian window of ``sigma_query``
  query points (:data:`SIGMA_QUERY` = 2, about 3.3 mm by 2.5 mm with the default workspace);
- the cell's label is the local error at the query point nearest to where a tap at the cell
  lands, not at its waypoint. Read at the waypoint, a label beside a wall promises a gain that the
  tap, landing on the edge, never delivers, and an explorer trained on it taps there again and again.

**The one-step gain** (:func:`one_step_gains_mm`) of K candidate cells [mm]: the RMSE now minus
the RMSE after the contact the scan predicts for each cell alone, from the env's
:class:`~tactile_env.surface_estimate.SurfaceEstimate` by its what-if query
(``rmse_if_added_mm``, the oracle's lookahead): the env's state is never touched. It is exact
(the env's reward) for a tap at the cell's scan node, approximate for a tap at its centre.

Both hold for the env's own contacts only without contact noise (``contact_noise_m = 0``): with
noise a tap lands off the scan's contact. A random pose is fine (the scan is of the posed object).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter

from tactile_env.cells import CellGrid
from tactile_env.env import TactileExploreEnv
from tactile_env.ground_truth import GroundTruth
from tactile_env.surface_estimate import SurfaceEstimate
from tactile_env.workspace import Workspace, scan_grid_xy_m

#: Width of the Gaussian window of the local error [query points], the prototype's.
SIGMA_QUERY = 2.0


def nearest_query_index(workspace: Workspace, xy_m: np.ndarray) -> np.ndarray:
    """The flat (x-major) index i * N + j of the query point nearest to each point.

    Args:
        workspace: the workspace of the query grid.
        xy_m: points (..., 2) [m]; those outside the workspace get the nearest border point's.

    Returns:
        The indices, int (...).
    """
    n = workspace.query_grid_n
    q = np.rint(np.asarray(xy_m, dtype=float) / workspace.high_xy_m * (n - 1)).astype(int)
    np.clip(q, 0, n - 1, out=q)
    return q[..., 0] * n + q[..., 1]


def cell_scan_nodes(grid: CellGrid, spacing_m: float) -> np.ndarray:
    """The scan node nearest to each cell's waypoint, as an index into the scan's nodes.

    Args:
        grid: the cell grid.
        spacing_m: the scan's spacing [m] (``truth.spacing_m``).

    Returns:
        Indices into ``scan_grid_xy_m(grid.workspace, spacing_m)`` (and so into
        ``truth.grid_contacts_m``), int (n_cells, n_cells), read only.
    """
    return _cell_scan_nodes(grid, float(spacing_m))


@lru_cache(maxsize=16)
def _cell_scan_nodes(grid: CellGrid, spacing_m: float) -> np.ndarray:
    nodes = scan_grid_xy_m(grid.workspace, spacing_m)
    # The scan is x-major: its nodes are (x_i, y_j) at row i * n_y + j, n_y the nodes with x = x_0.
    n_y = int(np.count_nonzero(nodes[:, 0] == nodes[0, 0]))
    axes = nodes.reshape(-1, n_y, 2)
    xs, ys = axes[:, 0, 0], axes[0, :, 1]
    centres = grid.centres_xy_m
    i = np.abs(centres[..., 0, None] - xs).argmin(axis=-1)
    j = np.abs(centres[..., 1, None] - ys).argmin(axis=-1)
    index = i * n_y + j
    index.flags.writeable = False  # shared by every caller through the cache
    return index


def cell_contacts_m(truth: GroundTruth, grid: CellGrid) -> np.ndarray:
    """The contact a tap at each cell's waypoint gives, as the scan predicts it (module docstring).

    Args:
        truth: the benchmark scan of the env's object.
        grid: the cell grid.

    Returns:
        The contacts (x, y, z), (n_cells, n_cells, 3) [m].
    """
    return truth.grid_contacts_m[cell_scan_nodes(grid, truth.spacing_m)]


def local_error_mm(
    reconstruction_m: np.ndarray, truth: GroundTruth, workspace: Workspace, sigma_query: float = SIGMA_QUERY
) -> np.ndarray:
    """The local RMS error of a reconstruction, sqrt(G_sigma * e^2) (module docstring).

    Args:
        reconstruction_m: the reconstruction on the query grid, (N * N,) [m], x-major.
        truth: the benchmark scan; its ``surface_m`` is the reference.
        workspace: the workspace of the query grid.
        sigma_query: the Gaussian's standard deviation [query points].

    Returns:
        The local error on the query grid, (N, N) [mm], index [i, j] = (x_i, y_j).
    """
    n = workspace.query_grid_n
    error_mm = 1000.0 * (np.asarray(reconstruction_m) - truth.surface_m).reshape(n, n)
    return np.sqrt(gaussian_filter(error_mm**2, sigma_query))


def contact_aware_target_mm(
    reconstruction_m: np.ndarray, truth: GroundTruth, grid: CellGrid, sigma_query: float = SIGMA_QUERY
) -> np.ndarray:
    """The per-cell label: the local error where a tap at the cell lands (module docstring).

    Args:
        reconstruction_m: the reconstruction on the query grid, (N * N,) [m], x-major.
        truth: the benchmark scan.
        grid: the cell grid.
        sigma_query: the local error's window [query points].

    Returns:
        The labels, float32 (n_cells, n_cells) [mm], index [a, b] = cell (a, b).
    """
    local_mm = local_error_mm(reconstruction_m, truth, grid.workspace, sigma_query).ravel()
    landing = nearest_query_index(grid.workspace, cell_contacts_m(truth, grid)[..., :2])
    return local_mm[landing].astype(np.float32)


def one_step_gains_mm(surface: SurfaceEstimate, truth: GroundTruth, grid: CellGrid, cells_ab: np.ndarray) -> np.ndarray:
    """The RMSE reduction of adding, alone, the contact the scan predicts for each of K cells.

    Args:
        surface: the estimate, scored against ``truth.surface_m`` (the env's); it is not changed.
        truth: the benchmark scan.
        grid: the cell grid.
        cells_ab: the cells (a, b), int (K, 2).

    Returns:
        RMSE now minus RMSE with the cell's contact added, (K,) [mm].

    Raises:
        ValueError: ``cells_ab`` is not (K, 2) integers inside the grid.
    """
    cells_ab = np.asarray(cells_ab)
    if cells_ab.ndim != 2 or cells_ab.shape[1] != 2 or not np.issubdtype(cells_ab.dtype, np.integer):
        raise ValueError(f"cells_ab must be integers of shape (K, 2), got {cells_ab.dtype} {cells_ab.shape}")
    if cells_ab.size and (cells_ab.min() < 0 or cells_ab.max() >= grid.n_cells):
        raise ValueError(f"cells_ab must lie in [0, {grid.n_cells}), got {cells_ab.min()}..{cells_ab.max()}")
    contacts_m = cell_contacts_m(truth, grid)[cells_ab[:, 0], cells_ab[:, 1]]
    return surface.rmse_mm - surface.rmse_if_added_mm(contacts_m)


class PrivilegedLabels:
    """The labels of an env's current state (module docstring); for training and oracles only.

    Each call reads the env as it is then: its benchmark scan, reconstruction and surface
    estimate, through the env's public read-only accessors.

    Args:
        env: a TactileExplore env, wrapped or not (``env.unwrapped`` is a
            :class:`~tactile_env.env.TactileExploreEnv`).
        n_cells: cells per side of the :class:`~tactile_env.cells.CellGrid`.

    Attributes:
        env: the unwrapped env.
        grid: the cell grid.

    Raises:
        TypeError: ``env`` is not a TactileExplore env.
        ValueError: a bad ``n_cells``.
    """

    def __init__(self, env: Any, n_cells: int = 40) -> None:
        unwrapped = getattr(env, "unwrapped", None)
        if not isinstance(unwrapped, TactileExploreEnv):
            raise TypeError(f"PrivilegedLabels needs a TactileExplore env, got {type(env).__name__}")
        self.env = unwrapped
        self.grid = CellGrid(unwrapped.workspace, n_cells)

    def _truth(self) -> GroundTruth:
        if self.env.truth is None:
            raise RuntimeError("the env has no benchmark scan yet: reset it before asking for labels")
        return self.env.truth

    def target_mm(self, sigma_query: float = SIGMA_QUERY) -> np.ndarray:
        """:func:`contact_aware_target_mm` of the current reconstruction, float32 (n_cells, n_cells) [mm]."""
        return contact_aware_target_mm(self.env.reconstruction_m, self._truth(), self.grid, sigma_query)

    def cell_contacts_m(self) -> np.ndarray:
        """:func:`cell_contacts_m` of the env's object, (n_cells, n_cells, 3) [m]."""
        return cell_contacts_m(self._truth(), self.grid)

    def gains_mm(self, cells_ab: np.ndarray) -> np.ndarray:
        """:func:`one_step_gains_mm` of the cells ``cells_ab`` (K, 2) in the current state, (K,) [mm]."""
        return one_step_gains_mm(self.env.surface_estimate, self._truth(), self.grid, cells_ab)
