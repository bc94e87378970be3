"""The non-adaptive baselines: uniform random waypoints and a raster scan."""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache

import numpy as np
from scipy.spatial import cKDTree

from agents.base import Agent, EnvLike
from tactile_env.validation import check_integer
from tactile_env.workspace import Workspace


class RandomAgent(Agent):
    """Waypoints uniform over the workspace (the paper's random selection, section IV-B.2).

    Args:
        workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: seed of the waypoints' generator (see :class:`agents.base.Agent`).
    """

    def __init__(self, workspace: Workspace | EnvLike, *, seed: int | None = None) -> None:
        super().__init__(workspace, seed=seed)

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self._uniform_xy_m(rng)


def boustrophedon_lattice_m(workspace: Workspace, shape: tuple[int, int]) -> np.ndarray:
    """The cell centres of an nx x ny lattice over the workspace in boustrophedon order.

    Rows run along x; row r has y = (r + 1/2) dy and runs towards +x when r is even, -x when odd.

    Args:
        workspace: the workspace the lattice covers.
        shape: (nx, ny), the cells along x and along y.

    Returns:
        The cell centres in visiting order, (nx * ny, 2) [m].
    """
    nx, ny = shape
    xs = (np.arange(nx) + 0.5) * workspace.size_x_m / nx
    ys = (np.arange(ny) + 0.5) * workspace.size_y_m / ny
    rows = [np.column_stack([xs if r % 2 == 0 else xs[::-1], np.full(nx, y)]) for r, y in enumerate(ys)]
    return np.concatenate(rows)


def coverage_gap_m(workspace: Workspace, waypoints_m: np.ndarray) -> float:
    """The largest distance from a query-grid point to its nearest waypoint.

    Args:
        workspace: the workspace whose query grid is measured.
        waypoints_m: the waypoints (x, y), (n, 2) [m].

    Returns:
        The distance [m].
    """
    distances, _ = cKDTree(waypoints_m).query(workspace.query_xy_m)
    return float(np.max(distances))


@lru_cache(maxsize=32)
def raster_shape(workspace: Workspace, n_contacts: int) -> tuple[int, int]:
    """The (nx, ny) lattice of a raster scan of ``n_contacts`` waypoints.

    Candidates are the lattices with nx * ny >= n_contacts and ny minimal for nx (or nx for ny).
    The one whose first ``n_contacts`` waypoints leave the smallest :func:`coverage_gap_m` wins,
    then the one with squarer cells, then the one with fewer points. Squareness alone is not
    enough: for 150 contacts in 13 cm x 10 cm the squarest lattice is 14 x 11 (9.3 mm x 9.1 mm
    cells), but the budget ends four points short of its last row and leaves a 14 mm hole in a
    corner, whereas 15 x 10 (8.7 mm x 10 mm cells) is visited completely.

    Args:
        workspace: the workspace the scan covers.
        n_contacts: the contact budget.

    Returns:
        (nx, ny), the cells along x and along y.
    """
    width, height = workspace.size_x_m, workspace.size_y_m
    pairs = {(nx, math.ceil(n_contacts / nx)) for nx in range(1, n_contacts + 1)}
    pairs |= {(math.ceil(n_contacts / ny), ny) for ny in range(1, n_contacts + 1)}

    def aspect_error(pair: tuple[int, int]) -> float:
        return abs(math.log((width / pair[0]) / (height / pair[1])))

    def cost(pair: tuple[int, int]) -> tuple[float, float, int]:
        visited = boustrophedon_lattice_m(workspace, pair)[:n_contacts]
        return round(coverage_gap_m(workspace, visited), 9), aspect_error(pair), pair[0] * pair[1]

    def gap_lower_bound(pair: tuple[int, int]) -> float:
        # a workspace corner is a query point, half a cell diagonal from the nearest cell centre
        return math.hypot(width / pair[0], height / pair[1]) / 2.0

    ordered = sorted(pairs, key=gap_lower_bound)
    best_pair, best_cost = ordered[0], cost(ordered[0])
    for pair in ordered[1:]:
        if gap_lower_bound(pair) > best_cost[0] + 1e-9:
            break
        pair_cost = cost(pair)
        if pair_cost < best_cost:
            best_pair, best_cost = pair, pair_cost
    return best_pair


class GridAgent(Agent):
    """A non-adaptive raster scan that covers the workspace evenly within a budget of contacts.

    The lattice is :func:`raster_shape`; the waypoint is the k-th lattice point in boustrophedon
    order, k the number of contacts in the observation (so the agent is stateless); past the
    end of the lattice the scan starts again.

    Args:
        workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: unused (the scan is deterministic); kept for the common interface.
        n_contacts: the contact budget the lattice is laid out for; None (the default) takes the
            episode's budget from the observation (the length of its ``contact_mask``).

    Raises:
        ValueError: ``n_contacts`` is not None or a positive integer.

    Attributes:
        budget_: the contact budget of the last observation (the length of its ``contact_mask``).
    """

    def __init__(
        self, workspace: Workspace | EnvLike, *, seed: int | None = None, n_contacts: int | None = None
    ) -> None:
        super().__init__(workspace, seed=seed)
        if n_contacts is not None:
            check_integer("GridAgent.n_contacts", n_contacts, minimum=1)
        self.n_contacts = n_contacts

    def waypoints_m(self, budget: int | None = None) -> np.ndarray:
        """All lattice waypoints in visiting order, for ``n_contacts`` or else ``budget``.

        Args:
            budget: the contact budget, used when the agent has no ``n_contacts``.

        Returns:
            The waypoints, (nx * ny, 2) [m].

        Raises:
            ValueError: neither ``n_contacts`` nor ``budget`` is given.
        """
        n_contacts = self.n_contacts if self.n_contacts is not None else budget
        if n_contacts is None:
            raise ValueError("GridAgent needs n_contacts, or a budget from the observation")
        return boustrophedon_lattice_m(self.workspace, raster_shape(self.workspace, int(n_contacts)))

    def _act(self, obs: Mapping[str, np.ndarray], slot: int) -> np.ndarray:
        self.budget_ = len(obs["contact_mask"])
        return super()._act(obs, slot)

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        waypoints = self.waypoints_m(getattr(self, "budget_", None))
        return waypoints[len(contacts_m) % len(waypoints)]
