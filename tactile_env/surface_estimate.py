"""The surface estimate of an episode: the contacts' reconstruction with its table prior, and its score.

This is the one home of what the contacts say about the object and how good that is, the role of
panda-gym's ``Task`` (the env only composes it with the simulation):

- **The table prior** (:func:`table_prior_xy_m`): the object lies inside the workspace, so the
  table height z = 0 is a sound prior at its border. The reconstruction starts from
  ``TABLE_PRIOR_SITES_PER_SIDE`` = 4 sites per side (16 in all) at table height on a rectangle
  ``TABLE_PRIOR_MARGIN_M`` = 5 mm outside the workspace, so that every query point lies strictly
  inside the convex hull of the sites, where natural-neighbour interpolation is defined. The GP
  agents put more sites on the same rectangle (their prior must cover the whole border within a
  length scale, not only span a hull).
- **The reconstruction**: natural-neighbour (Sibson) interpolation of the prior and the contacts on
  the workspace's query grid (paper section V-A), updated one contact at a time
  (:class:`tactile_env.reconstruction.IncrementalNaturalNeighbour`), or from scratch
  (:func:`reconstruct_m`, for the benchmark scan).
- **The score**: the RMSE [mm] against the benchmark surface on the query grid (the paper's metric,
  Fig. 7), and the reward of a contact, the RMSE reduction it brings [mm].
- **What if** (:meth:`SurfaceEstimate.rmse_if_added_mm`, :meth:`SurfaceEstimate.values_if_added_m`):
  the RMSE or the surface the estimate would have after one more contact, computed on a copy,
  the estimate left unchanged (the oracle's lookahead).
"""

from __future__ import annotations

import numpy as np

from tactile_env.reconstruction import IncrementalNaturalNeighbour, natural_neighbour, rmse_mm
from tactile_env.workspace import Workspace

#: How far outside the workspace the table-height prior sites lie [m].
TABLE_PRIOR_MARGIN_M = 0.005
#: Prior sites per side of the rectangle in the reconstruction: 16 in all, enough for its hull.
TABLE_PRIOR_SITES_PER_SIDE = 4


def table_prior_xy_m(
    workspace: Workspace, per_side: int = TABLE_PRIOR_SITES_PER_SIDE, margin_m: float = TABLE_PRIOR_MARGIN_M
) -> np.ndarray:
    """Sites of the table prior (z = 0) on a rectangle ``margin_m`` outside the workspace, shape (4 * per_side, 2) [m].

    Counter-clockwise from the lower left corner, ``per_side`` evenly spaced sites per side, each
    side's end corner being the next side's first site.

    Args:
        workspace: the workspace the rectangle surrounds.
        per_side: sites per side.
        margin_m: distance of the rectangle from the workspace's border [m].
    """
    low = np.asarray(workspace.low_xy_m, dtype=float) - margin_m
    high = np.asarray(workspace.high_xy_m, dtype=float) + margin_m
    fractions = np.arange(per_side) / per_side
    bottom = np.column_stack([low[0] + fractions * (high[0] - low[0]), np.full(per_side, low[1])])
    right = np.column_stack([np.full(per_side, high[0]), low[1] + fractions * (high[1] - low[1])])
    top = np.column_stack([high[0] - fractions * (high[0] - low[0]), np.full(per_side, high[1])])
    left = np.column_stack([np.full(per_side, low[0]), high[1] - fractions * (high[1] - low[1])])
    return np.vstack([bottom, right, top, left])


def reconstruct_m(workspace: Workspace, contacts_m: np.ndarray, *, insert_into_prior: bool = False) -> np.ndarray:
    """The reconstruction of the contacts with the table prior, from scratch.

    What a :class:`SurfaceEstimate` given the same contacts holds (to about 1e-12 m: the incremental
    update sums in another order), computed in one go.

    Args:
        workspace: the workspace (its query grid and table prior).
        contacts_m: the contacts (n, 3) [m].
        insert_into_prior: insert the contacts, in order, into the prior's triangulation instead
            of triangulating all sites with qhull (``natural_neighbour(..., base_sites=)``): the same
            surface to rounding, faster for many contacts that each lie near the one before (a
            scan's). Off by default, so that the per-tap benchmark surfaces stay bit for bit
            those already stored and published.

    Returns:
        The surface on the query grid, (N * N,) [m].
    """
    prior_xy_m = table_prior_xy_m(workspace)
    sites = np.vstack([prior_xy_m, contacts_m[:, :2]])
    values = np.concatenate([np.zeros(len(prior_xy_m)), contacts_m[:, 2]])
    base_sites = len(prior_xy_m) if insert_into_prior else 0
    return natural_neighbour(sites, values, workspace.query_xy_m, base_sites=base_sites)


class SurfaceEstimate:
    """The reconstruction of one episode's contacts on the query grid, scored against the benchmark surface.

    Args:
        workspace: the workspace; its query grid is where the surface is estimated and scored.

    Attributes:
        workspace: as given.
    """

    def __init__(self, workspace: Workspace) -> None:
        self.workspace = workspace
        prior_xy_m = table_prior_xy_m(workspace)
        self._reconstruction = IncrementalNaturalNeighbour(workspace.query_xy_m, prior_xy_m, np.zeros(len(prior_xy_m)))
        self._benchmark_m: np.ndarray | None = None
        self._rmse_mm = self._score(self.values_m)

    def reset(self) -> None:
        """Forget every contact: back to the table prior alone (the flat table). The benchmark stays."""
        self._reconstruction.reset()
        self._rmse_mm = self._score(self.values_m)

    @property
    def values_m(self) -> np.ndarray:
        """The estimated surface on the query grid, shape (N * N,) [m], x-major. Read only: do not modify."""
        return self._reconstruction.values

    @property
    def benchmark_m(self) -> np.ndarray | None:
        """The benchmark surface scored against, shape (N * N,) [m]; None for no score.

        Set it when the object changes (it can be replaced at any time; the contacts stay).
        """
        return self._benchmark_m

    @benchmark_m.setter
    def benchmark_m(self, benchmark_m: np.ndarray | None) -> None:
        self._benchmark_m = benchmark_m
        self._rmse_mm = self._score(self.values_m)

    @property
    def rmse_mm(self) -> float:
        """The RMSE of the estimate against the benchmark surface [mm]; NaN while no benchmark is set."""
        return self._rmse_mm

    def add(self, contact_m: np.ndarray) -> float:
        """Add a contact (x, y, z) [m] to the estimate.

        Returns:
            The reward: the RMSE reduction the contact brought, RMSE before minus after [mm]
            (NaN while no benchmark is set).
        """
        rmse_before_mm = self._rmse_mm
        self._reconstruction.add(contact_m[:2], contact_m[2])
        self._rmse_mm = self._score(self.values_m)
        return rmse_before_mm - self._rmse_mm

    def values_if_added_m(self, contact_m: np.ndarray) -> np.ndarray:
        """The surface (N * N,) [m] that :meth:`add` of ``contact_m`` (x, y, z) [m] would give.

        Computed on a copy: the estimate is unchanged.
        """
        return self._reconstruction.values_with(contact_m[:2], contact_m[2])

    def rmse_if_added_mm(self, contacts_m: np.ndarray) -> np.ndarray:
        """The RMSE [mm] the estimate would have after adding each of ``contacts_m`` (k, 3) [m] alone, shape (k,).

        Each candidate is tried on its own, on a copy: the estimate is unchanged. NaN while no
        benchmark is set.
        """
        return np.array([self._score(self.values_if_added_m(contact_m)) for contact_m in contacts_m], dtype=float)

    def _score(self, values_m: np.ndarray) -> float:
        if self._benchmark_m is None:
            return float("nan")
        return rmse_mm(values_m, self._benchmark_m)
