"""Exploration by GP-regression uncertainty, after Yi et al. 2016 as the paper describes it (sections II, III-B).

Also the part the GP agents share (:class:`GPAgentBase`): the first random contacts, the model
selection and the BLAS thread limit.
"""

from __future__ import annotations

import abc
import contextlib
import functools
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

import numpy as np
from threadpoolctl import ThreadpoolController

from agents.base import Agent, EnvLike, ScoreMapInfo
from agents.gp import (
    DEFAULT_MODEL_SELECTION,
    GPFit,
    HoldoutCV,
    signal_variance_m2,
    squared_loss,
)
from tactile_env.surface_estimate import table_prior_xy_m
from tactile_env.validation import check_bool, check_choice, check_integer
from tactile_env.workspace import Workspace

#: Table-height prior sites per side of the border rectangle given to the GPs: 19 per side, 76 in
#: all, about 7 mm (x) and 5.5 mm (y) apart, within the smallest length scale searched but one
#: (:data:`agents.gp.DEFAULT_LENGTH_SCALES_M`), so the prior covers the whole border and not
#: only the 16 points the reconstruction needs for its convex hull.
GP_PRIOR_SITES_PER_SIDE = 19

#: Where the first of the ``n_random_initial`` waypoints lies: "random" (uniform, as the others)
#: or "centre" (the workspace centre, as in the authors' code).
FIRST_WAYPOINTS: tuple[str, ...] = ("random", "centre")


@functools.cache
def _threadpools() -> ThreadpoolController:
    return ThreadpoolController()


@contextlib.contextmanager
def blas_threads_limited(n_threads: int | None) -> Iterator[None]:
    """Limit the BLAS libraries' thread pools inside the block.

    Args:
        n_threads: the threads allowed; ``None`` leaves the pools as they are.

    Yields:
        None, inside the limit.
    """
    if n_threads is None:
        yield
        return
    with _threadpools().limit(limits=n_threads, user_api="blas"):
        yield


class GPAgentBase(Agent):
    """An agent that starts with uniform random contacts and then decides from GP models.

    Args:
        workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: seed of the random initial waypoints and of the hold-out splits (see :class:`agents.base.Agent`).
        n_random_initial: number of uniform random contacts before the models take over (the
            paper samples two "to form the initial hypothesis"); at least 1, as a GP needs data.
        model_selection: the hold-out CV grids and splits (:class:`agents.gp.HoldoutCV`).
        blas_threads: BLAS threads during a decision; ``None`` leaves the process setting. The
            default 1 suits the small matrices (n <= a few hundred): threads gain little there, and
            when the cores are busy (two benchmark workers, say) OpenBLAS' threaded ``eigh`` of a
            150 x 150 matrix was measured 40 times slower than the single-threaded one.
        first_waypoint: a key of :data:`FIRST_WAYPOINTS`: the first initial waypoint uniform
            random (default) or at the workspace centre.
        border_prior_sites_per_side: prior sites per side of the rectangle (default
            :data:`GP_PRIOR_SITES_PER_SIDE`).
        border_prior: add table-height (z = 0) sites on the rectangle 5 mm outside the workspace
            to the GPs' training data (default True). The env's reconstruction is padded with
            table-height sites on that same rectangle
            (:func:`tactile_env.surface_estimate.table_prior_xy_m`, the one definition), so without
            them the GPs know less than the reconstruction: their variance is largest on the
            border, which the reconstruction already takes for table, and GP regression then
            spends about half of its contacts there. The authors' code does the same:
            ``addPaddingPoints.m`` (MATLAB, ``@surfaceModelRandom``) adds 4 * nPoints - 4 border
            points at the reference surface's lowest z to the training data of the GPs, and
            ``padBoundingBox`` in the C++ code likewise. Here they come
            :data:`GP_PRIOR_SITES_PER_SIDE` per side; they are never held out in the model
            selection. ``False`` gives the agents of the first version (contacts only).

    Raises:
        ValueError: a parameter is out of range or not one of its choices.
        TypeError: ``border_prior`` is not a bool.
    """

    def __init__(
        self,
        workspace: Workspace | EnvLike,
        *,
        seed: int | None = None,
        n_random_initial: int = 2,
        model_selection: HoldoutCV = DEFAULT_MODEL_SELECTION,
        blas_threads: int | None = 1,
        border_prior: bool = True,
        border_prior_sites_per_side: int = GP_PRIOR_SITES_PER_SIDE,
        first_waypoint: str = "random",
    ) -> None:
        super().__init__(workspace, seed=seed)
        owner = type(self).__name__
        border_prior = check_bool(f"{owner}.border_prior", border_prior)
        check_integer(f"{owner}.border_prior_sites_per_side", border_prior_sites_per_side, minimum=1)
        check_choice(f"{owner}.first_waypoint", first_waypoint, FIRST_WAYPOINTS)
        check_integer(f"{owner}.n_random_initial", n_random_initial, minimum=1)
        if not isinstance(model_selection, HoldoutCV):
            raise ValueError(f"{owner}.model_selection must be an agents.gp.HoldoutCV, got {model_selection!r}")
        if blas_threads is not None:
            check_integer(f"{owner}.blas_threads", blas_threads, minimum=1)
        self.n_random_initial = n_random_initial
        self.model_selection = model_selection
        self.blas_threads = blas_threads
        self.border_prior = border_prior
        self.border_prior_sites_per_side = border_prior_sites_per_side
        self.first_waypoint = first_waypoint

    def _training_data(self, contacts_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """The GPs' inputs (n_prior + n, 2) [m], heights (n_prior + n, 1) [m] and n_prior.

        The prior sites come first, at table height, when ``border_prior`` is on.
        """
        if not self.border_prior:
            return contacts_m[:, :2], contacts_m[:, 2:], 0
        prior_xy_m = table_prior_xy_m(self.workspace, per_side=self.border_prior_sites_per_side)
        x_m = np.vstack([prior_xy_m, contacts_m[:, :2]])
        z_m = np.vstack([np.zeros((len(prior_xy_m), 1)), contacts_m[:, 2:]])
        return x_m, z_m, len(prior_xy_m)

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if len(contacts_m) < self.n_random_initial:
            self.last_maps_ = {}
            if self.first_waypoint == "centre" and len(contacts_m) == 0:
                return 0.5 * (self.workspace.low_xy_m + self.workspace.high_xy_m)
            return self._uniform_xy_m(rng)
        with blas_threads_limited(self.blas_threads):
            return self._model_xy_m(contacts_m, rng)

    @abc.abstractmethod
    def _model_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The waypoint (2,) [m] from the models of the contacts (n >= n_random_initial, 3) [m]."""


class GPRAgent(GPAgentBase):
    """Sample where a GP regression of the height z on (x, y) is least certain.

    The first ``n_random_initial`` waypoints are uniform random (as in the paper); after that
    the waypoint is the query-grid point of largest predictive variance eq. (2) of a GP with
    the RBF kernel eq. (3), whose (l, lambda) are chosen by hold-out CV on the height error
    (section III-B.3). The prior mean is the table plane z = 0 and sigma^2 the mean square of z
    (:func:`agents.gp.signal_variance_m2`). Exact ties go to the first grid point in x-major order.

    Its parameters are those of :class:`GPAgentBase`. Presets: ``"paper"`` (the defaults) and
    ``"no_border_prior"`` (``border_prior=False``, the ablation: the GP sees the contacts only).

    Attributes:
        gp_: the fitted :class:`agents.gp.GPFit` of the last decision (z in metres).
        last_maps_: ``"variance"`` [m^2] and ``"mean"`` [m] on the query grid.
    """

    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "paper": {},
        "no_border_prior": {"border_prior": False},
    }
    score_map: ClassVar[str | None] = "variance"
    score_map_info: ClassVar[ScoreMapInfo | None] = ScoreMapInfo("GP variance", "max", "mm²", 1e6)

    def _model_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        x_m, z_m, n_prior = self._training_data(contacts_m)
        [(eigen, noise_ratio)] = self.model_selection.select(x_m, [z_m], [squared_loss], rng, n_prior)
        # sigma^2 from the contacts: the prior sites add no information on the object's heights
        self.gp_ = GPFit.fit(eigen, z_m, noise_ratio, signal_variance_m2(contacts_m[:, 2]))
        axes_m = self.workspace.query_axes_m
        variance = self.gp_.grid_variance(axes_m)  # eq. (2)
        n = self.workspace.query_grid_n
        self.last_maps_ = {"variance": variance.reshape(n, n), "mean": self.gp_.grid_mean(axes_m).reshape(n, n)}
        return self.workspace.query_xy_m[int(np.argmax(variance))]
