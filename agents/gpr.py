"""Exploration by GP-regression uncertainty, after Yi et al. 2016 as the paper describes it (sections II, III-B).

Also the part the GP agents share (:class:`GPAgentBase`): the first random contacts, the model
selection and the BLAS thread limit.
"""

from __future__ import annotations

import abc
import contextlib
import functools
from collections.abc import Iterator
from typing import ClassVar

import numpy as np
from threadpoolctl import ThreadpoolController

from agents.base import Agent, EnvLike, check_integer
from agents.gp import (
    DEFAULT_MODEL_SELECTION,
    GPFit,
    HoldoutCV,
    signal_variance_m2,
    squared_loss,
)
from tactile_env.workspace import Workspace


@functools.cache
def _threadpools() -> ThreadpoolController:
    return ThreadpoolController()


@contextlib.contextmanager
def blas_threads_limited(n_threads: int | None) -> Iterator[None]:
    """Limit the BLAS libraries' thread pools to ``n_threads`` inside the block (``None``: leave them)."""
    if n_threads is None:
        yield
        return
    with _threadpools().limit(limits=n_threads, user_api="blas"):
        yield


class GPAgentBase(Agent):
    """An agent that starts with uniform random contacts and then decides from GP models.

    Arguments:
        n_random_initial: number of uniform random contacts before the models take over (the
            paper samples two "to form the initial hypothesis"); at least 1, as a GP needs data.
        model_selection: the hold-out CV grids and splits (:class:`agents.gp.HoldoutCV`).
        blas_threads: BLAS threads during a decision; ``None`` leaves the process setting. The
            default 1 suits the small matrices (n <= a few hundred): threads gain little there, and
            when the cores are busy (two benchmark workers, say) OpenBLAS' threaded ``eigh`` of a
            150 x 150 matrix was measured 40 times slower than the single-threaded one.
    """

    def __init__(
        self,
        workspace: Workspace | EnvLike,
        *,
        seed: int | None = None,
        n_random_initial: int = 2,
        model_selection: HoldoutCV = DEFAULT_MODEL_SELECTION,
        blas_threads: int | None = 1,
    ) -> None:
        super().__init__(workspace, seed=seed)
        owner = type(self).__name__
        check_integer(f"{owner}.n_random_initial", n_random_initial, 1)
        if not isinstance(model_selection, HoldoutCV):
            raise ValueError(f"{owner}.model_selection must be an agents.gp.HoldoutCV, got {model_selection!r}")
        if blas_threads is not None:
            check_integer(f"{owner}.blas_threads", blas_threads, 1)
        self.n_random_initial = n_random_initial
        self.model_selection = model_selection
        self.blas_threads = blas_threads

    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if len(contacts_m) < self.n_random_initial:
            self.last_maps_ = {}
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

    Arguments: those of :class:`GPAgentBase`.

    Attributes set by decisions:
        gp_: the fitted :class:`agents.gp.GPFit` of the last decision (z in metres).
        last_maps_: ``"variance"`` [m^2] and ``"mean"`` [m] on the query grid.
    """

    score_map: ClassVar[str | None] = "variance"

    def __init__(
        self,
        workspace: Workspace | EnvLike,
        *,
        seed: int | None = None,
        n_random_initial: int = 2,
        model_selection: HoldoutCV = DEFAULT_MODEL_SELECTION,
        blas_threads: int | None = 1,
    ) -> None:
        super().__init__(
            workspace,
            seed=seed,
            n_random_initial=n_random_initial,
            model_selection=model_selection,
            blas_threads=blas_threads,
        )

    def _model_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        x_m, z_m = contacts_m[:, :2], contacts_m[:, 2:]
        [(eigen, noise_ratio)] = self.model_selection.select(x_m, [z_m], [squared_loss], rng)
        self.gp_ = GPFit.fit(eigen, z_m, noise_ratio, signal_variance_m2(z_m))
        axes_m = self.workspace.query_axes_m
        variance = self.gp_.grid_variance(axes_m)  # eq. (2)
        n = self.workspace.query_grid_n
        self.last_maps_ = {"variance": variance.reshape(n, n), "mean": self.gp_.grid_mean(axes_m).reshape(n, n)}
        return self.workspace.query_xy_m[int(np.argmax(variance))]
