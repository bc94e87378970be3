"""The cell grid of the workspace, and the six cell-aligned channels computed from an observation.

**The grid.** The query grid has N x N points (``workspace.query_grid_n``, 80); a :class:`CellGrid`
of n x n cells (n = ``n_cells``, 40 by default) groups them into blocks of f x f = (N / n)^2 query
points, x-major as the query grid: cell [a, b] holds the query points (x_i, y_j) with i // f = a
and j // f = b (2 x 2 points with the defaults). A point of the workspace belongs to the cell of
its nearest query point (:meth:`CellGrid.cell_of_xy_m`). The waypoint of a cell is the centre of
its block, the mean of its query points [m] (:attr:`CellGrid.centres_xy_m`); in action units
(:attr:`CellGrid.centres_action`) it is what :meth:`Workspace.xy_m_to_action` gives.

**The channels** (:func:`cell_channels`), float32 (6, n, n), index [c, a, b] = channel c of cell [a, b]:

0. reconstruction height, ``maps[0] / 255`` (so z / height_m), the mean over the cell, in [0, 1];
1. sampled mask, 1 where any query point of the cell is marked in ``maps[1]``, else 0;
2. Euclidean distance [cells] from the cell to the nearest sampled cell, / n, capped at
   :data:`DISTANCE_CAP` = 2 (2 everywhere before the first contact), in [0, 2];
3. x of the cell centre in action units, in [-1, 1];
4. y likewise;
5. budget used, ``1 - budget_left``, as a constant plane, in [0, 1].

They are computed exactly as the learned explorer's prototype computed its input (same order,
scaling and float32 arithmetic), so that nets trained on that input read these channels unchanged.

The grid lies below the environment wrappers, the agents and training alike (its inputs are the
workspace and an observation), so that none of them imports another for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from gymnasium import spaces
from scipy.ndimage import distance_transform_edt

from tactile_env.validation import check_integer
from tactile_env.workspace import Workspace

#: Channels of :func:`cell_channels`.
N_CHANNELS = 6
#: Channel 2's value far from, or before, every contact [fraction of the grid's side].
DISTANCE_CAP = 2.0
#: The range of each channel of :func:`cell_channels`, in channel order (module docstring).
CHANNEL_LOW = np.array([0.0, 0.0, 0.0, -1.0, -1.0, 0.0], dtype=np.float32)
CHANNEL_HIGH = np.array([1.0, 1.0, DISTANCE_CAP, 1.0, 1.0, 1.0], dtype=np.float32)


@dataclass(frozen=True)
class CellGrid:
    """An n_cells x n_cells grid of blocks of the workspace's query grid (module docstring).

    Attributes:
        workspace: the workspace whose query grid is pooled.
        n_cells: cells per side, an integer >= 2 that divides ``workspace.query_grid_n``.
    """

    workspace: Workspace
    n_cells: int = 40

    def __post_init__(self) -> None:
        if not isinstance(self.workspace, Workspace):
            raise TypeError(f"CellGrid.workspace must be a Workspace, got {type(self.workspace).__name__}")
        n = self.workspace.query_grid_n
        # stored as a builtin int, so that a numpy integer does not leak into reprs and configs
        object.__setattr__(self, "n_cells", check_integer("CellGrid.n_cells", self.n_cells, 2, n))
        if n % self.n_cells:
            divisors = [d for d in range(2, n + 1) if n % d == 0]
            raise ValueError(
                f"CellGrid.n_cells must divide query_grid_n = {n} (one of {divisors}), got {self.n_cells!r}"
            )

    @property
    def factor(self) -> int:
        """Query points per cell side, f = N / n_cells."""
        return self.workspace.query_grid_n // self.n_cells

    @property
    def size(self) -> int:
        """The number of cells, n_cells ** 2."""
        return self.n_cells**2

    def cell_of_index(self, index: int) -> tuple[int, int]:
        """The cell (a, b) of the flat x-major index ``index`` = a * n_cells + b, in [0, size)."""
        index = check_integer("cell index", index, 0, self.size - 1)
        a, b = divmod(index, self.n_cells)
        return a, b

    @cached_property
    def centres_xy_m(self) -> np.ndarray:
        """The waypoint of every cell, shape (n_cells, n_cells, 2) [m]: the mean of its query points."""
        xs, ys = self.workspace.query_axes_m
        f = self.factor
        cx = xs.reshape(self.n_cells, f).mean(axis=1)
        cy = ys.reshape(self.n_cells, f).mean(axis=1)
        gx, gy = np.meshgrid(cx, cy, indexing="ij")
        return np.stack([gx, gy], axis=-1)

    @cached_property
    def centres_action(self) -> np.ndarray:
        """The env action of every cell's waypoint, shape (n_cells, n_cells, 2), float32 in [-1, 1]."""
        return self.workspace.xy_m_to_action(self.centres_xy_m).astype(np.float32)

    def mean_pool(self, grid: np.ndarray) -> np.ndarray:
        """(..., N, N) on the query grid -> (..., n_cells, n_cells), the mean of each block."""
        f, n = self.factor, self.n_cells
        grid = np.asarray(grid)
        return grid.reshape(*grid.shape[:-2], n, f, n, f).mean(axis=(-3, -1))

    def max_pool(self, grid: np.ndarray) -> np.ndarray:
        """(..., N, N) on the query grid -> (..., n_cells, n_cells), the maximum of each block."""
        f, n = self.factor, self.n_cells
        grid = np.asarray(grid)
        return grid.reshape(*grid.shape[:-2], n, f, n, f).max(axis=(-3, -1))

    def upsample(self, cells: np.ndarray) -> np.ndarray:
        """(..., n_cells, n_cells) -> (..., N, N), each cell's value on its query points."""
        f = self.factor
        return np.repeat(np.repeat(np.asarray(cells), f, axis=-2), f, axis=-1)

    def cell_of_xy_m(self, xy_m: np.ndarray) -> np.ndarray:
        """The (a, b) cell of points (..., 2) [m], through their nearest query point; int, shape (..., 2).

        Points outside the workspace get the cell of the nearest border point.
        """
        n = self.workspace.query_grid_n
        xy_m = np.asarray(xy_m, dtype=float)
        q = np.rint(xy_m / self.workspace.high_xy_m * (n - 1)).astype(int)
        return np.clip(q, 0, n - 1) // self.factor


def cell_channels(maps: np.ndarray, budget_left: float | np.ndarray, grid: CellGrid) -> np.ndarray:
    """The six channels of one observation (module docstring), float32 (6, n_cells, n_cells).

    Args:
        maps: the observation's ``maps``, uint8 (2, N, N) (:mod:`tactile_env.observation`).
        budget_left: the observation's ``budget_left``, the fraction of the budget left in [0, 1]
            (a number or an array holding one).
        grid: the cell grid; its workspace's query grid must be the maps' grid.

    Returns:
        The channels, index [c, a, b] = channel c of cell [a, b].

    Raises:
        ValueError: maps of another shape than (2, N, N).
    """
    maps = np.asarray(maps)
    n_query = grid.workspace.query_grid_n
    if maps.shape != (2, n_query, n_query):
        raise ValueError(f"maps must have shape (2, {n_query}, {n_query}) (the query grid), got {maps.shape}")
    n = grid.n_cells
    out = np.empty((N_CHANNELS, n, n), dtype=np.float32)
    # The float32 arithmetic below is the prototype's, operation for operation: nets trained on its
    # channels must see the same numbers to the last bit.
    out[0] = grid.mean_pool(maps[0].astype(np.float32)) / 255.0
    sampled = grid.max_pool(maps[1]) > 0
    out[1] = sampled
    if sampled.any():
        out[2] = np.minimum(distance_transform_edt(~sampled) / n, DISTANCE_CAP)
    else:
        out[2] = DISTANCE_CAP
    out[3:5] = np.moveaxis(grid.centres_action, -1, 0)
    out[5] = 1.0 - float(np.asarray(budget_left).reshape(-1)[0])
    return out


def cell_channels_space(grid: CellGrid) -> spaces.Box:
    """The flat Box of :func:`cell_channels` as an observation holds it: float32 (6 * n_cells ** 2,).

    Entry c * n_cells ** 2 + a * n_cells + b is channel c of cell [a, b] (the (6, n, n) array
    flattened in C order; ``reshape(6, n, n)`` restores it); the bounds are each channel's range
    (:data:`CHANNEL_LOW`, :data:`CHANNEL_HIGH`).
    """
    per_channel = grid.size
    return spaces.Box(
        low=np.repeat(CHANNEL_LOW, per_channel),
        high=np.repeat(CHANNEL_HIGH, per_channel),
        shape=(N_CHANNELS * per_channel,),
        dtype=np.float32,
    )
