"""Active exploration by GP classification of height bands: the paper's Algorithm 1 (section III-C).

The paper leaves some points open; they are read here as follows.

* "For the first twenty samples the number of classes is restricted to two" (III-C.1): the model
  built on n <= 20 contacts has two classes, on 21..30 four, on 31..40 six, ... (the samples are
  the data labelled, and "the first twenty" include the twentieth).
* "At each location, we sum the probability of all classes" (III-C.3): summed class probabilities
  are 1 everywhere and could not guide an argmin, so P_c is read as the classifier's confidence,
  lowest on class boundaries: by default the margin between the largest and the second-largest
  class score of eq. (4) (zero exactly where eq. (4) changes its decision, as in margin sampling
  for active learning), over its maximum on the grid. With two classes the codes give f_1 = -f_0, so the sum over the
  classes of the scores clipped at 0 is |f_0|, half the margin: the literal sum gives the same map.
* P_r, the exploration map, is a confidence too, 1 - v / max v with v the variance eq. (2) of a
  GP regression of z, so that the argmin of Algorithm 1, line 5 prefers class boundaries and,
  through P_r, unexplored places. Far from every contact the class scores fade to 0 as well, so
  unexplored places are low in both maps: that is where the paper's exploration term acts.
* "The best validation error" (III-B.3) of the classifier is by default the squared loss on the
  class codes, the misclassification rate breaking ties (``class_loss="error"`` swaps them).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from agents.base import EnvLike, ScoreMapInfo
from agents.gp import (
    DEFAULT_MODEL_SELECTION,
    GPFit,
    HoldoutCV,
    ValidationLoss,
    code_squared_loss,
    misclassification_loss,
    signal_variance_m2,
    squared_loss,
)
from agents.gpr import GP_PRIOR_SITES_PER_SIDE, GPAgentBase
from tactile_env.validation import check_choice, check_integer
from tactile_env.workspace import Workspace


def class_band_count(
    n_contacts: int,
    *,
    n_classes_initial: int = 2,
    initial_contacts: int = 20,
    n_classes_step: int = 2,
    step_every_contacts: int = 10,
) -> int:
    """Number of classes for a model built on ``n_contacts`` contacts (section III-C.1).

    With the defaults: 2 for n <= 20, 4 for 21..30, 6 for 31..40.

    Args:
        n_contacts: the contacts the model is built on.
        n_classes_initial: the classes while n_contacts <= ``initial_contacts``.
        initial_contacts: the contacts up to which ``n_classes_initial`` holds.
        n_classes_step: the classes added for every further ``step_every_contacts`` contacts begun.
        step_every_contacts: the contacts per step.

    Returns:
        The number of classes.
    """
    if n_contacts <= initial_contacts:
        return n_classes_initial
    return n_classes_initial + n_classes_step * math.ceil((n_contacts - initial_contacts) / step_every_contacts)


def scheduled_band_count(n_contacts: int, band_schedule: Sequence[tuple[int, int]]) -> int:
    """Number of classes from a table of (fewer_than_contacts, n_classes) rows.

    :data:`AUTHORS_BAND_SCHEDULE` is the authors' code written as such a table.

    Args:
        n_contacts: the contacts the model is built on.
        band_schedule: the rows, in increasing ``fewer_than_contacts``.

    Returns:
        The ``n_classes`` of the first row with n_contacts < fewer_than_contacts; the last row's beyond its end.
    """
    for fewer_than, n_classes in band_schedule:
        if n_contacts < fewer_than:
            return n_classes
    return band_schedule[-1][1]


def band_labels(z: np.ndarray, n_classes: int) -> np.ndarray:
    """Band index of each height (section III-C.2).

    [min z, max z] is split into ``n_classes`` equal intervals, closed on the left; max z goes in
    the top band. When all heights are equal there is one band, label 0.

    Args:
        z: the heights [m], any shape.
        n_classes: the number of bands.

    Returns:
        The band index of each height, an integer array of the shape of ``z``.
    """
    z = np.asarray(z, dtype=float)
    if z.size == 0:
        return np.zeros(z.shape, dtype=int)
    low, high = float(np.min(z)), float(np.max(z))
    if n_classes == 1 or not high > low:
        return np.zeros(z.shape, dtype=int)
    return np.minimum(np.floor((z - low) / (high - low) * n_classes).astype(int), n_classes - 1)


def _normalised(values: np.ndarray) -> np.ndarray:
    peak = float(np.max(values))
    return values / peak if peak > 0.0 else np.zeros_like(values)


def margin_confidence(scores: np.ndarray) -> np.ndarray:
    """Largest minus second-largest class score of eq. (4), over its grid maximum; (m,) in [0, 1]."""
    top_two = np.partition(scores, scores.shape[1] - 2, axis=1)[:, -2:]
    return _normalised(top_two[:, 1] - top_two[:, 0])


def abs_score_confidence(
    scores: np.ndarray, bands: np.ndarray | None = None, n_classes: int | None = None
) -> np.ndarray:
    """A first reading of the authors' code: 1 - |f| / max |f|, maximised over all bands; (m,) in [0, 1].

    The uncertainty of band c is u_c = 1 - |f_c| / max_grid |f_c| (1 where the one-vs-rest score
    f_c crosses zero, i.e. on that band's boundary); the least certain band gives max_c u_c; the
    confidence is 1 - max_c u_c = min_c |f_c| / max_grid |f_c|. ``bands`` and ``n_classes`` are
    not used. :func:`authors_confidence` is what the released code does.

    Args:
        scores: the class scores, (m, n_columns).
        bands: unused (the common signature of :data:`CONFIDENCES`).
        n_classes: unused.

    Returns:
        The confidence, (m,) in [0, 1].
    """
    magnitude = np.abs(scores)
    peaks = np.max(magnitude, axis=0)
    per_band = np.divide(magnitude, peaks, out=np.zeros_like(magnitude), where=peaks > 0.0)
    return np.min(per_band, axis=1)


def authors_start_band(n_bins: int) -> int:
    """The lowest band (0-based) whose uncertainty the authors' P_c reads, for their ``nBins``.

    ``updateNBins`` in ``@surfaceModelActiveGP/updateModel.m`` (:data:`AUTHORS_CODE_SOURCE`) sets
    ``startBin`` (1-based) to 2 when nBins becomes 3 and to 3 from nBins 6 on: the table's band,
    and then the band above it, are left out of P_c.
    """
    return 0 if n_bins < 3 else 1 if n_bins < 6 else 2


def authors_confidence(scores: np.ndarray, bands: np.ndarray, n_classes: int) -> np.ndarray:
    """P_c of the authors' MATLAB code, ``getSurfaceUncertainty`` in ``@surfaceModelActiveGP/updateModel.m``.

    Their classifier has nBins = n_classes - 1 one-vs-rest columns, for bands 0 .. nBins - 1; the
    top band is the row of all -1 codes (``binContacts.m``), with no column. Each column's
    uncertainty is 1 - min-max-normalised |f_c| over the grid; P_c's uncertainty is the largest of
    those from ``startBin`` (:func:`authors_start_band`) to nBins; the confidence returned here is
    1 minus it, so that the argmin of Algorithm 1 is their argmax. Here every band present has a
    column (``bands``, the band index of each): the top band's and those below ``startBin`` are
    left out, as in their code (all columns are used if that leaves none).

    Args:
        scores: the class scores, (m, n_columns).
        bands: the band index of each column, (n_columns,).
        n_classes: the number of classes of the model (their nBins + 1).

    Returns:
        The confidence, (m,) in [0, 1].
    """
    bands = np.asarray(bands)
    used = (bands >= authors_start_band(n_classes - 1)) & (bands <= n_classes - 2)
    if not used.any():
        used = bands < bands.max()
    magnitude = np.abs(scores[:, used])
    low, high = magnitude.min(axis=0), magnitude.max(axis=0)
    span = high - low
    normalised = np.divide(magnitude - low, span, out=np.zeros_like(magnitude), where=span > 0.0)
    return np.min(normalised, axis=1)


def _margin(scores: np.ndarray, bands: np.ndarray, n_classes: int) -> np.ndarray:
    return margin_confidence(scores)


#: P_c readings by name: (class scores (m, n_columns >= 2), the band index of each column, the
#: number of classes) -> confidence (m,) in [0, 1], lowest on boundaries.
CONFIDENCES: dict[str, Callable[[np.ndarray, np.ndarray, int], np.ndarray]] = {
    "margin": _margin,
    "abs_score": abs_score_confidence,
    "authors": authors_confidence,
}


def min_max_normalised(values: np.ndarray) -> np.ndarray:
    """(values - min) / (max - min) (0 where all are equal): the authors' ``normalise``."""
    low, span = float(np.min(values)), float(np.ptp(values))
    return (values - low) / span if span > 0.0 else np.zeros_like(values)


#: Scalings of the regression variance into the exploration map, P_r = 1 - scaled variance.
VARIANCE_SCALINGS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "max": _normalised,
    "min_max": min_max_normalised,
}


#: Where the ``authors_code`` preset is read from: tacman-fp7/object-surface-exploration, master at
#: commit 42f8910, folder ``matlab-object-surface-exloration-simulation/`` (the active-GP files there
#: are those of commit cfe7520, June 2016, which kept them under ``matlabScripts/``).
AUTHORS_CODE_SOURCE = "tacman-fp7/object-surface-exploration@42f8910:matlab-object-surface-exloration-simulation/"

#: The authors' class count by contact count, as (fewer_than_contacts, n_classes) rows of
#: :func:`scheduled_band_count`: 2 classes up to 32 contacts, 4 for 33-47, 7 for 48-62, 10 for
#: 63-77, 13 from 78 on (nBins + 1 for nBins = 1, 3, 6, 9, 12; ``updateNBins`` tests
#: ``length(contactLocations) > firstBinThreshold * k + (nPoints * 4 - 2)`` with 4 nPoints - 4
#: padding points in the list and firstBinThreshold = 15, i.e. n > 15 k + 2). Their C++ port
#: (``src/surfaceModelGPActive.cpp``, ``updateNBins``) counts n > 15 k, two contacts earlier.
AUTHORS_BAND_SCHEDULE: tuple[tuple[int, int], ...] = ((33, 2), (48, 4), (63, 7), (78, 10), (79, 13))


#: Hold-out criteria of the classifier by name (see :mod:`agents.gp`).
CLASS_LOSSES: dict[str, ValidationLoss] = {
    "squared": code_squared_loss,
    "error": misclassification_loss,
}


class GPCAgent(GPAgentBase):
    """The paper's Algorithm 1: sample on the boundaries of a GP classifier of height bands.

    At each decision on n contacts (the first ``n_random_initial`` are uniform random):
    1. n_classes from :func:`class_band_count` (or :func:`scheduled_band_count` with ``band_schedule``);
    2. labels from :func:`band_labels`; bands without a contact are dropped;
    3. P_c: each class coded as -1 with +1 at its index, learned by regularised least squares
       eq. (1) with the RBF kernel eq. (3), (l, lambda) by hold-out CV (criterion ``class_loss``),
       turned into a confidence by ``confidence`` (see the module docstring); with a single
       class there is no boundary, P_c is 0 everywhere and the regression term decides;
    4. P_r = 1 - v / max v, v the variance eq. (2) of a GP regression of z (as in
       :class:`agents.gpr.GPRAgent`, same CV splits);
    5. the waypoint is the query-grid argmin of (1 - alpha) P_c + alpha P_r; exact ties go to the
       first grid point in x-major order.

    Presets: ``"paper"`` (the defaults), ``"no_border_prior"`` (the GPs see the contacts only, as in
    the first version) and ``"authors_code"`` (the authors' released MATLAB code, each constant
    cited in :attr:`presets`: alpha 0.025, :data:`AUTHORS_BAND_SCHEDULE`, P_c by
    :func:`authors_confidence`, min-max scaled variance, the first waypoint at the workspace
    centre, 316 border prior sites, one hold-out split of 10 %). Their border points lie on the
    workspace's edge; here they are on the env's prior rectangle, 5 mm outside it.

    Args:
        workspace, seed: as in :class:`agents.gpr.GPAgentBase`.
        alpha: weight of the exploration map P_r (Algorithm 1, line 0).
        n_classes_initial, initial_contacts, n_classes_step, step_every_contacts: the class-band
            schedule of :func:`class_band_count`.
        band_schedule: a table of (fewer_than_contacts, n_classes) rows for
            :func:`scheduled_band_count`; replaces the four parameters above when given.
        confidence: the reading of P_c, a key of :data:`CONFIDENCES`.
        variance_scaling: how P_r scales the variance, a key of :data:`VARIANCE_SCALINGS`: ``"max"``
            (v / max v) or ``"min_max"`` (the authors' min-max normalisation).
        class_loss: the classifier's hold-out criterion, a key of :data:`CLASS_LOSSES`: ``"squared"``
            (squared loss on the class codes, misclassification rate as tie-break) or ``"error"``
            (the reverse). The paper says only "best validation error"; P_c uses the scores' size,
            which the misclassification rate cannot see (:func:`agents.gp.code_squared_loss`).
        n_random_initial, first_waypoint, model_selection, blas_threads, border_prior,
            border_prior_sites_per_side: as in :class:`agents.gpr.GPAgentBase`; classifier and
            regressor share the hold-out splits and the prior sites.

    Raises:
        ValueError: a parameter is out of range or not one of its choices.
        TypeError: ``border_prior`` is not a bool.

    Attributes:
        classifier_: the fitted class-score model (:class:`agents.gp.GPFit`), ``None`` while one class.
        classes_: the band indices present, one per column of the class scores.
        gp_: the fitted GP regression of z [m].
        last_maps_: ``"score"`` (the blend minimised), ``"confidence"`` (P_c), ``"exploration"`` (P_r),
            ``"variance"`` [m^2] and ``"labels"`` (eq. (4), as band index; -1 while one class).
    """

    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "paper": {},
        "no_border_prior": {"border_prior": False},
        "authors_code": {
            # AUTHORS_CODE_SOURCE: surfaceModelActiveGP.m sets lRate = 0.025
            "alpha": 0.025,
            # updateNBins (updateModel.m): nBins = 1, 3, 6, 9, 12 once n > 15 k + 2 real contacts, and
            # binContacts.m cuts the heights into nBins + 1 bands (the top one without a column)
            "band_schedule": AUTHORS_BAND_SCHEDULE,
            "confidence": "authors",  # getSurfaceUncertainty (updateModel.m)
            "variance_scaling": "min_max",  # getSurfaceUncertaintyGP: normalise(), min-max
            # surfaceModelRandom.m: the first point is the centre of the object's box, then the model
            "first_waypoint": "centre",
            "n_random_initial": 1,
            # addPaddingPoints.m: 4 nPoints - 4 = 316 border points (nPoints = 80 in surfaceModelRandom.m at
            # 42f8910; the paper's 150-contact runs used nPoints = 60, 236 points), at the height of the
            # nearest point of their table-extended scan, i.e. table height
            "border_prior_sites_per_side": 79,
            # getGPModel (updateModel.m): GURLS hold-out with nholdouts = 1 and hoproportion = 0.1
            "model_selection": HoldoutCV(n_splits=1, validation_fraction=0.1),
        },
    }
    score_map: ClassVar[str | None] = "score"
    score_map_info: ClassVar[ScoreMapInfo | None] = ScoreMapInfo("GPC score (1−α)·P_c + α·P_r", "min")
    classifier_: GPFit | None  # set by each decision, None while one class

    def __init__(
        self,
        workspace: Workspace | EnvLike,
        *,
        seed: int | None = None,
        alpha: float = 0.3,
        n_classes_initial: int = 2,
        initial_contacts: int = 20,
        n_classes_step: int = 2,
        step_every_contacts: int = 10,
        band_schedule: Sequence[tuple[int, int]] | None = None,
        confidence: str = "margin",
        variance_scaling: str = "max",
        class_loss: str = "squared",
        n_random_initial: int = 2,
        first_waypoint: str = "random",
        model_selection: HoldoutCV = DEFAULT_MODEL_SELECTION,
        blas_threads: int | None = 1,
        border_prior: bool = True,
        border_prior_sites_per_side: int = GP_PRIOR_SITES_PER_SIDE,
    ) -> None:
        super().__init__(
            workspace,
            seed=seed,
            n_random_initial=n_random_initial,
            first_waypoint=first_waypoint,
            model_selection=model_selection,
            blas_threads=blas_threads,
            border_prior=border_prior,
            border_prior_sites_per_side=border_prior_sites_per_side,
        )
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"GPCAgent.alpha must lie in [0, 1], got {alpha!r}")
        check_integer("GPCAgent.n_classes_initial", n_classes_initial, minimum=1)
        check_integer("GPCAgent.initial_contacts", initial_contacts, minimum=0)
        check_integer("GPCAgent.n_classes_step", n_classes_step, minimum=0)
        check_integer("GPCAgent.step_every_contacts", step_every_contacts, minimum=1)
        if band_schedule is not None:
            rows = [tuple(row) for row in band_schedule]
            ok = bool(rows) and all(len(r) == 2 and int(r[1]) == r[1] and r[1] >= 1 for r in rows)
            if not ok or any(a[0] >= b[0] for a, b in itertools.pairwise(rows)):
                raise ValueError(
                    "GPCAgent.band_schedule must be a non-empty sequence of (fewer_than_contacts, n_classes) "
                    f"pairs with increasing contact counts and n_classes >= 1, got {band_schedule!r}"
                )
        check_choice("GPCAgent.confidence", confidence, CONFIDENCES)
        check_choice("GPCAgent.variance_scaling", variance_scaling, VARIANCE_SCALINGS)
        check_choice("GPCAgent.class_loss", class_loss, CLASS_LOSSES)
        self.alpha = alpha
        self.n_classes_initial = n_classes_initial
        self.initial_contacts = initial_contacts
        self.n_classes_step = n_classes_step
        self.step_every_contacts = step_every_contacts
        self.band_schedule = band_schedule
        self.confidence = confidence
        self.variance_scaling = variance_scaling
        self.class_loss = class_loss

    def n_classes(self, n_contacts: int) -> int:
        """Algorithm 1, line 1: the number of class bands for a model on ``n_contacts`` contacts."""
        if self.band_schedule is not None:
            return scheduled_band_count(n_contacts, self.band_schedule)
        return class_band_count(
            n_contacts,
            n_classes_initial=self.n_classes_initial,
            initial_contacts=self.initial_contacts,
            n_classes_step=self.n_classes_step,
            step_every_contacts=self.step_every_contacts,
        )

    def _model_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n_contacts = len(contacts_m)
        # the border prior's table-height sites are labelled like contacts (the authors bin them too)
        x_m, z_m, n_prior = self._training_data(contacts_m)
        n_classes = self.n_classes(n_contacts)
        labels = band_labels(z_m[:, 0], n_classes)  # Algorithm 1, lines 1-2
        self.classes_, class_index = np.unique(labels, return_inverse=True)
        n, axes_m = self.workspace.query_grid_n, self.workspace.query_axes_m
        if len(self.classes_) >= 2:
            codes = np.where(class_index[:, None] == np.arange(len(self.classes_)), 1.0, -1.0)  # section III-B.2
            (eigen_c, ratio_c), (eigen_r, ratio_r) = self.model_selection.select(
                x_m, [codes, z_m], [CLASS_LOSSES[self.class_loss], squared_loss], rng, n_prior
            )
            self.classifier_ = GPFit.fit(eigen_c, codes, ratio_c)
            scores = self.classifier_.grid_mean(axes_m)  # eq. (1), (m, n_classes)
            confidence = CONFIDENCES[self.confidence](scores, self.classes_, n_classes)  # Algorithm 1, line 3
            predicted = self.classes_[np.argmax(scores, axis=1)]  # eq. (4)
        else:
            [(eigen_r, ratio_r)] = self.model_selection.select(x_m, [z_m], [squared_loss], rng, n_prior)
            self.classifier_ = None
            confidence = np.zeros(n * n)
            predicted = np.full(n * n, -1)
        self.gp_ = GPFit.fit(eigen_r, z_m, ratio_r, signal_variance_m2(contacts_m[:, 2]))
        variance = self.gp_.grid_variance(axes_m)  # eq. (2)
        exploration = 1.0 - VARIANCE_SCALINGS[self.variance_scaling](variance)  # Algorithm 1, line 4
        score = (1.0 - self.alpha) * confidence + self.alpha * exploration  # Algorithm 1, line 5
        self.last_maps_ = {
            name: values.reshape(n, n)
            for name, values in (
                ("score", score),
                ("confidence", confidence),
                ("exploration", exploration),
                ("variance", variance),
                ("labels", predicted),
            )
        }
        return self.workspace.query_xy_m[int(np.argmin(score))]
