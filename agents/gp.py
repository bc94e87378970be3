"""Gaussian-process arithmetic shared by the GP agents (paper section III-B); numpy and scipy's BLAS.

Inputs are contact positions (x, y) [m] in the Workspace frame. They stay in metres: the
kernel eq. (3) is isotropic, and a per-axis standardisation would stretch the 10 cm side
against the 13 cm side and turn the kernel's circles into ellipses; metres are already
of order 0.1, so squared distances are well conditioned, and length scales read in metres.

Parametrisation of eq. (3), k(x, x') = sigma^2 exp(-|x - x'|^2 / 2 l^2) + lambda delta:
write K = sigma^2 R with R the unit-amplitude RBF Gram matrix and rho = lambda / sigma^2.
The delta term of eq. (3) is the lambda I of eqs. (1)-(2), counted once. Then

    mean      f(x) = r_x^T (R + rho I)^{-1} y                          eq. (1)
    variance  v(x) = sigma^2 (1 - r_x^T (R + rho I)^{-1} r_x)          eq. (2), of the latent f

and with the eigendecomposition R = Q diag(e) Q^T, (R + rho I)^{-1} = Q diag(1 / (e + rho)) Q^T:
one ``eigh`` per length scale serves every rho of the model selection and the final fit.

Model selection (section III-B.3) is hold-out cross-validation over (l, rho). sigma is not
searched: the mean eq. (1), hence every validation error, depends on sigma and lambda only
through rho; sigma^2 scales the variance eq. (2) but moves no argmax. The regression agents
set sigma^2 from the data (:func:`signal_variance_m2`) and report lambda = rho sigma^2.

Threads: nothing here starts a thread; the BLAS library's own pool is sized by the caller
(the GP agents limit it during a decision, see :class:`agents.gpr.GPAgentBase`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas, lapack

from tactile_env.validation import check_integer

#: Length scales l searched by hold-out CV [m]: a log grid from 2 mm (about the 1.6 mm query-grid
#: spacing) to 60 mm (about half the workspace).
DEFAULT_LENGTH_SCALES_M: tuple[float, ...] = (0.0020, 0.0047, 0.0110, 0.0258, 0.0600)
#: Ratios rho = lambda / sigma^2 searched by hold-out CV: decades from 1e-6 to 1.
DEFAULT_NOISE_RATIOS: tuple[float, ...] = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)

#: Floor of sigma^2 [m^2] so that a table-only data set (all z = 0) still has a positive prior.
MIN_SIGNAL_VARIANCE_M2 = 1e-8

#: A validation loss: (targets (..., n_val, n_out), predictions (..., n_val, n_out), broadcast) ->
#: criteria (..., n_criteria), compared lexicographically, lower is better.
ValidationLoss = Callable[[np.ndarray, np.ndarray], np.ndarray]


def rbf_kernel(a_m: np.ndarray, b_m: np.ndarray, length_scale_m: float) -> np.ndarray:
    """Unit-amplitude RBF exp(-|a - b|^2 / 2 l^2), the R of eq. (3), between two sets of points.

    Args:
        a_m: points (n_a, 2) [m].
        b_m: points (n_b, 2) [m].
        length_scale_m: l [m].

    Returns:
        The kernel matrix, (n_a, n_b).
    """
    squared = (a_m[:, None, 0] - b_m[None, :, 0]) ** 2 + (a_m[:, None, 1] - b_m[None, :, 1]) ** 2
    return np.exp(squared * (-0.5 / length_scale_m**2))


def _axis_factors(
    axes_m: tuple[np.ndarray, np.ndarray], b_m: np.ndarray, length_scale_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """exp(-dx^2 / 2 l^2) (n, len(xs)) and exp(-dy^2 / 2 l^2) (n, len(ys)) between points and grid axes."""
    xs, ys = axes_m
    scale = -0.5 / length_scale_m**2
    return np.exp(scale * (b_m[:, None, 0] - xs[None, :]) ** 2), np.exp(scale * (b_m[:, None, 1] - ys[None, :]) ** 2)


def grid_rbf_kernel(axes_m: tuple[np.ndarray, np.ndarray], b_m: np.ndarray, length_scale_m: float) -> np.ndarray:
    """The RBF between the product grid ``axes_m = (xs, ys)`` and points.

    Rows are x-major like :attr:`Workspace.query_xy_m`. The kernel factorises over the axes,
    exp(-(dx^2 + dy^2) / 2 l^2) = exp(-dx^2 / 2 l^2) exp(-dy^2 / 2 l^2), so only
    (len(xs) + len(ys)) * n exponentials are taken instead of len(xs) * len(ys) * n. The array
    is Fortran-ordered (each point's column contiguous), as BLAS takes it without a copy.

    Args:
        axes_m: the grid's axes (xs, ys) [m].
        b_m: points (n, 2) [m].
        length_scale_m: l [m].

    Returns:
        The kernel matrix, (len(xs) * len(ys), n).
    """
    along_x, along_y = _axis_factors(axes_m, b_m, length_scale_m)
    return (along_x[:, :, None] * along_y[:, None, :]).reshape(len(b_m), -1).T


def signal_variance_m2(z_m: np.ndarray) -> float:
    """sigma^2 of eq. (3) from the data: the mean square of z about the prior mean, the table z = 0.

    Args:
        z_m: the heights [m].

    Returns:
        sigma^2 [m^2], at least :data:`MIN_SIGNAL_VARIANCE_M2`.
    """
    return max(float(np.mean(np.square(z_m))), MIN_SIGNAL_VARIANCE_M2) if len(z_m) else MIN_SIGNAL_VARIANCE_M2


def squared_loss(targets: np.ndarray, predictions: np.ndarray) -> np.ndarray:
    """Mean squared validation error.

    Args:
        targets: the held-out targets, (..., n_val, n_out).
        predictions: their predictions, broadcast against ``targets``.

    Returns:
        The criteria, (..., 1).
    """
    return np.mean((predictions - targets) ** 2, axis=(-2, -1))[..., None]


def _class_criteria(targets: np.ndarray, predictions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    wrong = np.argmax(predictions, axis=-1) != np.argmax(targets, axis=-1)
    return np.mean(wrong, axis=-1), squared_loss(targets, predictions)[..., 0]


def misclassification_loss(targets: np.ndarray, predictions: np.ndarray) -> np.ndarray:
    """Misclassification rate of eq. (4), then the squared loss as tie-break; criteria (..., 2).

    Args:
        targets: the held-out class codes of section III-B.2 (+1 at the class, -1 elsewhere),
            (..., n_val, n_classes).
        predictions: their predicted scores, broadcast against ``targets``.

    Returns:
        The criteria, (..., 2).
    """
    return np.stack(_class_criteria(targets, predictions), axis=-1)


def code_squared_loss(targets: np.ndarray, predictions: np.ndarray) -> np.ndarray:
    """Squared loss on the class codes, then the misclassification rate as tie-break; criteria (..., 2).

    The squared loss sees how well the scores are calibrated, not only their argmax: on a few
    validation points the misclassification rate ties often and then favours near nearest-neighbour
    models (l of the order of the query spacing) whose scores vanish a few l from every contact.

    Args:
        targets: the held-out class codes, (..., n_val, n_classes).
        predictions: their predicted scores, broadcast against ``targets``.

    Returns:
        The criteria, (..., 2).
    """
    error, squared = _class_criteria(targets, predictions)
    return np.stack([squared, error], axis=-1)


@dataclass(frozen=True)
class KernelEigen:
    """The eigendecomposition R = Q diag(e) Q^T of the unit-amplitude RBF Gram matrix of ``x_m``.

    Attributes:
        x_m: the training inputs (n, 2) [m].
        length_scale_m: l of eq. (3) [m].
        gram: R, shape (n, n).
        eigvals: e, shape (n,), clipped at 0 against round-off.
        eigvecs: Q, shape (n, n).
    """

    x_m: np.ndarray
    length_scale_m: float
    gram: np.ndarray
    eigvals: np.ndarray
    eigvecs: np.ndarray

    @classmethod
    def of(cls, x_m: np.ndarray, length_scale_m: float) -> KernelEigen:
        """The decomposition of the Gram matrix of ``x_m`` at one length scale.

        Args:
            x_m: the training inputs (n, 2) [m].
            length_scale_m: l of eq. (3) [m].

        Returns:
            The decomposition.
        """
        gram = rbf_kernel(x_m, x_m, length_scale_m)
        eigvals, eigvecs = np.linalg.eigh(gram)
        return cls(x_m, float(length_scale_m), gram, np.clip(eigvals, 0.0, None), eigvecs)

    def solve(self, y: np.ndarray, noise_ratio: float) -> np.ndarray:
        """(R + rho I)^{-1} y.

        Args:
            y: the targets, (n, n_out).
            noise_ratio: rho.

        Returns:
            The solution, (n, n_out).
        """
        q = self.eigvecs
        return q @ ((q.T @ y) / (self.eigvals + noise_ratio)[:, None])

    def holdout_predictions(self, y: np.ndarray, noise_ratios: np.ndarray, val: np.ndarray) -> np.ndarray:
        """Predictions at ``x_m[val]``, each from a model fitted without them.

        Closed form of the refit: with A = R + rho I and G = A^{-1}, the hold-out residuals are
        y_V - f_V = (G_VV)^{-1} (G y)_V (G_VV^{-1} is the Schur complement of A_TT in A), so the
        full-data eigendecomposition serves every split and every rho; this equals refitting
        eq. (1) on the training part, up to round-off.

        Args:
            y: the targets, (n, n_out).
            noise_ratios: the rho to try, (n_rho,).
            val: one validation index set per row, (n_splits, n_val).

        Returns:
            The predictions, (n_splits, n_rho, n_val, n_out).
        """
        weights = 1.0 / (self.eigvals[None, :] + noise_ratios[:, None])  # (n_rho, n)
        q_val = self.eigvecs[val][:, None]  # (n_splits, 1, n_val, n)
        q_val_weighted = q_val * weights[None, :, None, :]  # (n_splits, n_rho, n_val, n)
        g_vv = q_val_weighted @ q_val.swapaxes(-1, -2)  # G_VV = Q_V diag(weights) Q_V^T
        g_y = q_val_weighted @ (self.eigvecs.T @ y)  # (G y)_V
        return y[val][:, None] - np.linalg.solve(g_vv, g_y)


@dataclass(frozen=True)
class GPFit:
    """A fitted GP / RLS model, eqs. (1)-(2), for fixed hyperparameters.

    Attributes:
        eigen: decomposition of the training Gram matrix at the chosen length scale.
        noise_ratio: rho = lambda / sigma^2.
        signal_variance: sigma^2, in the squared unit of y (m^2 for heights; 1 for class codes).
        coef: (R + rho I)^{-1} y, shape (n, n_out).
    """

    eigen: KernelEigen
    noise_ratio: float
    signal_variance: float
    coef: np.ndarray

    @classmethod
    def fit(cls, eigen: KernelEigen, y: np.ndarray, noise_ratio: float, signal_variance: float = 1.0) -> GPFit:
        """The model of eq. (1) on the targets ``y`` (n, n_out) at the inputs of ``eigen``.

        Args:
            eigen: the decomposition at the chosen length scale.
            y: the targets, (n, n_out).
            noise_ratio: rho = lambda / sigma^2.
            signal_variance: sigma^2, in the squared unit of ``y``.

        Returns:
            The fitted model.
        """
        return cls(eigen, float(noise_ratio), float(signal_variance), eigen.solve(y, noise_ratio))

    @property
    def length_scale_m(self) -> float:
        """l of eq. (3) [m]."""
        return self.eigen.length_scale_m

    @property
    def noise_variance(self) -> float:
        """lambda of eq. (3), in the unit of ``signal_variance``."""
        return self.noise_ratio * self.signal_variance

    def grid_mean(self, axes_m: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Eq. (1) on the product grid ``axes_m`` (x-major rows, as :func:`grid_rbf_kernel`).

        By the factorised kernel, output c at (x_i, y_j) is (E_x^T diag(coef_c) E_y)_ij: one
        (len(xs), n) x (n, len(ys)) product per output, without the (m, n) kernel matrix.

        Args:
            axes_m: the grid's axes (xs, ys) [m].

        Returns:
            The mean, (m, n_out) with m = len(xs) * len(ys).
        """
        along_x, along_y = _axis_factors(axes_m, self.eigen.x_m, self.length_scale_m)
        per_output = (along_x.T[None, :, :] * self.coef.T[:, None, :]) @ along_y  # (n_out, len(xs), len(ys))
        return per_output.reshape(len(per_output), -1).T

    def grid_variance(self, axes_m: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Eq. (2) on the product grid ``axes_m`` (x-major rows, as :func:`grid_rbf_kernel`).

        r^T (R + rho I)^{-1} r = |L^{-1} r|^2 with L L^T = R + rho I: for the one map of a decision a
        triangular factor does half the flops of the eigenvectors in the (m, n) x (n, n) product.

        Args:
            axes_m: the grid's axes (xs, ys) [m].

        Returns:
            The variance, (m,), in ``signal_variance``'s unit.

        Raises:
            numpy.linalg.LinAlgError: R + rho I is not numerically positive definite.
        """
        k_query = grid_rbf_kernel(axes_m, self.eigen.x_m, self.length_scale_m)
        factor = np.linalg.cholesky(self.eigen.gram + self.noise_ratio * np.eye(len(self.coef)))
        inverse_factor, info = lapack.dtrtri(factor, lower=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"dtrtri failed with info={info}")
        # rows (L^{-1} r)^T, written over the kernel matrix, which is not needed after
        projected = blas.dtrmm(1.0, inverse_factor, k_query, side=1, lower=1, trans_a=1, overwrite_b=1)
        explained = np.einsum("ij,ij->i", projected, projected)
        return self.signal_variance * np.clip(1.0 - explained, 0.0, None)


def holdout_splits(n: int, n_splits: int, validation_fraction: float, rng: np.random.Generator) -> list[np.ndarray]:
    """Random validation index sets for hold-out CV.

    Args:
        n: the number of data points.
        n_splits: the number of sets.
        validation_fraction: the share of the points in each set; round(validation_fraction * n),
            at least 1 and at most n - 1.
        rng: the generator of the draws.

    Returns:
        ``n_splits`` sorted index arrays.
    """
    n_val = min(max(1, round(validation_fraction * n)), n - 1)
    return [np.sort(rng.permutation(n)[:n_val]) for _ in range(n_splits)]


@dataclass(frozen=True)
class HoldoutCV:
    """Hold-out model selection of (l, rho), section III-B.3.

    The data are split ``n_splits`` times into training and validation parts; the (l, rho) of
    best average validation error is kept and the final model is refit on all the data. With
    fewer than ``min_contacts`` contacts a split says nothing, and the fallback values are used.

    Attributes:
        length_scales_m: l grid [m].
        noise_ratios: rho = lambda / sigma^2 grid.
        n_splits: number of random hold-out splits.
        validation_fraction: share of the contacts held out in each split (GURLS' default 0.2).
        min_contacts: fewest contacts for which CV is run.
        fallback_length_scale_m: l used below ``min_contacts`` [m].
        fallback_noise_ratio: rho used below ``min_contacts``.

    Raises:
        ValueError: a grid, count or fraction is out of range.
    """

    length_scales_m: tuple[float, ...] = DEFAULT_LENGTH_SCALES_M
    noise_ratios: tuple[float, ...] = DEFAULT_NOISE_RATIOS
    n_splits: int = 3
    validation_fraction: float = 0.2
    min_contacts: int = 5
    fallback_length_scale_m: float = 0.02
    fallback_noise_ratio: float = 0.01

    def __post_init__(self) -> None:
        # rho > 1e-10 keeps R + rho I numerically positive definite for the Cholesky factor of eq. (2)
        for name, bound in (("length_scales_m", 0.0), ("noise_ratios", 1e-10)):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.ndim != 1 or len(values) == 0 or not np.all(np.isfinite(values) & (values > bound)):
                raise ValueError(f"HoldoutCV.{name} must be a non-empty sequence of numbers > {bound:g}, got {values}")
        for name, minimum in (("n_splits", 1), ("min_contacts", 3)):
            check_integer(f"HoldoutCV.{name}", getattr(self, name), minimum=minimum)
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(f"HoldoutCV.validation_fraction must lie in (0, 1), got {self.validation_fraction!r}")
        if not self.fallback_length_scale_m > 0 or not self.fallback_noise_ratio > 1e-10:
            raise ValueError("HoldoutCV.fallback_length_scale_m must be > 0 and fallback_noise_ratio > 1e-10")

    def select(
        self,
        x_m: np.ndarray,
        targets: Sequence[np.ndarray],
        losses: Sequence[ValidationLoss],
        rng: np.random.Generator,
        n_prior: int = 0,
    ) -> list[tuple[KernelEigen, float]]:
        """The chosen (decomposition at l, rho) for each target (n, n_out_t) under its loss.

        All targets share the splits and the one decomposition per length scale; the
        decomposition returned is that of all of ``x_m``, ready for the final refit.

        The first ``n_prior`` rows are prior sites (the table border, see
        :class:`agents.gpr.GPAgentBase`): they are in the training part of every split but never
        validated, so the model is chosen by how well it predicts contacts, and the splits, hence
        the draws from ``rng``, are those of the contacts alone.

        Args:
            x_m: the inputs, prior sites first, (n, 2) [m].
            targets: the targets, each (n, n_out_t).
            losses: the validation loss of each target (:data:`ValidationLoss`).
            rng: the generator of the splits.
            n_prior: the prior sites at the start of ``x_m``.

        Returns:
            The (decomposition, rho) chosen for each target.
        """
        n_contacts = len(x_m) - n_prior
        if n_contacts < self.min_contacts:
            eigen = KernelEigen.of(x_m, self.fallback_length_scale_m)
            return [(eigen, self.fallback_noise_ratio)] * len(targets)
        stacked = np.concatenate(targets, axis=1)
        bounds = np.cumsum([0] + [t.shape[1] for t in targets])
        ratios = np.asarray(self.noise_ratios, dtype=float)
        eigens = [KernelEigen.of(x_m, length_scale) for length_scale in self.length_scales_m]
        val = n_prior + np.stack(holdout_splits(n_contacts, self.n_splits, self.validation_fraction, rng))
        # (n_l, n_splits, n_rho, n_val, n_out) predictions against (1, n_splits, 1, n_val, n_out) targets
        predictions = np.stack([eigen.holdout_predictions(stacked, ratios, val) for eigen in eigens])
        held_out = stacked[val][None, :, None]
        scores = [  # per target: (n_l, n_rho, n_criteria), averaged over the splits
            np.mean(loss(held_out[..., lo:hi], predictions[..., lo:hi]), axis=1)
            for loss, lo, hi in zip(losses, bounds[:-1], bounds[1:], strict=True)
        ]
        # exact ties (e.g. a flat table, where every model is right) go to the smoothest model:
        # the largest l, then the largest rho
        length_grid, ratio_grid = np.meshgrid(self.length_scales_m, ratios, indexing="ij")
        smoothness = (-ratio_grid.ravel(), -length_grid.ravel())
        chosen = []
        for mean_score in scores:
            criteria = mean_score.reshape(-1, mean_score.shape[-1]).T
            best = int(np.lexsort((*smoothness, *criteria[::-1]))[0])
            i_length, i_ratio = divmod(best, len(ratios))
            chosen.append((eigens[i_length], float(ratios[i_ratio])))
        return chosen


#: The model selection of the GP agents unless given another (a frozen, shared instance).
DEFAULT_MODEL_SELECTION = HoldoutCV()
