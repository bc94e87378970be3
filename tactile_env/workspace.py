"""The workspace box, its query grid and the action <-> metre mapping.

Frame: the table top is the plane z = 0; x and y span the workspace rectangle from its
corner at the origin; z points up, out of the table (the paper's Fig. 2(a)).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tactile_env.validation import check_integer, check_number


@dataclass(frozen=True)
class Workspace:
    """The volume searched for the object (paper section IV-B.2: 13 cm x 10 cm x 6 cm).

    Attributes:
        size_x_m: extent along x [m].
        size_y_m: extent along y [m].
        height_m: extent along z above the table [m]; the finger starts every waypoint here.
        query_grid_n: points per side of the evaluation grid (the paper's 80 x 80).
    """

    size_x_m: float = 0.130
    size_y_m: float = 0.100
    height_m: float = 0.060
    query_grid_n: int = 80

    def __post_init__(self) -> None:
        for name in ("size_x_m", "size_y_m", "height_m"):
            check_number(f"Workspace.{name}", getattr(self, name), strictly_positive=True, unit="m")
        check_integer("Workspace.query_grid_n", self.query_grid_n, 2)

    @property
    def low_xy_m(self) -> np.ndarray:
        """Lower corner (x, y) [m], shape (2,)."""
        return np.zeros(2)

    @property
    def high_xy_m(self) -> np.ndarray:
        """Upper corner (x, y) [m], shape (2,)."""
        return np.array([self.size_x_m, self.size_y_m])

    @cached_property
    def query_axes_m(self) -> tuple[np.ndarray, np.ndarray]:
        """The x and y coordinates of the query grid [m], each of shape (query_grid_n,)."""
        n = self.query_grid_n
        return np.linspace(0.0, self.size_x_m, n), np.linspace(0.0, self.size_y_m, n)

    @cached_property
    def query_xy_m(self) -> np.ndarray:
        """The query grid, shape (n * n, 2) [m], x-major: row i * n + j is (x_i, y_j).

        It is where reconstructions are evaluated and where agents choose waypoints
        (paper section III-C.5: a uniform grid of 80 x 80 points over the workspace).
        """
        xs, ys = self.query_axes_m
        grid_x, grid_y = np.meshgrid(xs, ys, indexing="ij")
        return np.column_stack([grid_x.ravel(), grid_y.ravel()])

    def action_to_xy_m(self, action: np.ndarray) -> np.ndarray:
        """Map actions in [-1, 1]^2 linearly onto the workspace rectangle; shape (..., 2) [m]."""
        action = np.asarray(action, dtype=float)
        return self.low_xy_m + (action + 1.0) * 0.5 * (self.high_xy_m - self.low_xy_m)

    def xy_m_to_action(self, xy_m: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`action_to_xy_m`; shape (..., 2), in [-1, 1] inside the workspace."""
        xy_m = np.asarray(xy_m, dtype=float)
        return 2.0 * (xy_m - self.low_xy_m) / (self.high_xy_m - self.low_xy_m) - 1.0


def scan_grid_xy_m(workspace: Workspace, spacing_m: float) -> np.ndarray:
    """Nodes of the benchmark scan's grid over the workspace, edges included.

    Args:
        workspace: the workspace.
        spacing_m: the grid's spacing [m].

    Returns:
        The nodes, (n, 2) [m], x-major.
    """
    xs = np.arange(0.0, workspace.size_x_m + 1e-9, spacing_m)
    ys = np.arange(0.0, workspace.size_y_m + 1e-9, spacing_m)
    grid_x, grid_y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([grid_x.ravel(), grid_y.ravel()])
