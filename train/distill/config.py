"""The configuration of a distillation run: ``train/hyperparams/distill.yml`` and the command line.

The hyperparameter file has the layout of the SB3 ones (a section keyed by ``TactileExplore-v0``);
its keys are the fields of :class:`DistillConfig` but ``objects``, ``max_contacts`` (given by
``env_kwargs.object`` and ``env_kwargs.max_contacts``, the defaults of ``--objects`` and
``--max-contacts``), ``seed``, ``eval_objects`` and ``torch_threads`` (the command line's), and
``config_file``. Every key must be there and no other: the file is the one home of the defaults.

The objects are kept apart, so that nothing is tuned on what is reported:

- ``objects``, the training shapes, and ``validation_objects``, the shapes that pick the round
  whose net the run ships, are train-family shapes ``random:K`` and disjoint;
- ``eval_objects`` (default: ``random-test:0-4`` and the six paper objects) are only reported:
  none of them may be a training or validation shape.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tactile_env.env import MAX_CONTACTS_LIMIT
from tactile_env.ground_truth import SCAN_METHODS
from tactile_env.objects import expand_object_specs
from tactile_env.validation import check_bool, check_choice, check_integer, check_number
from tactile_env.workspace import Workspace
from train.config import DEFAULT_EVAL_OBJECTS, HYPERPARAMS_DIR, load_hyperparams

#: The ``algo`` of a distillation run, in its ``config.yml``.
ALGO = "distill"
#: The shipped hyperparameter file.
DEFAULT_CONFIG_FILE = HYPERPARAMS_DIR / "distill.yml"
#: Contact counts at which the evaluation reports the RMSE (those up to ``max_contacts``, and it).
REPORT_CONTACTS = (25, 50, 100, 150)
#: Fields not given by the hyperparameter file's keys of the same name.
_NOT_IN_FILE = ("algo", "objects", "max_contacts", "seed", "eval_objects", "torch_threads", "config_file")
#: Fields that change what the collection of labelled states produces (a shard's digest).
_COLLECTION_FIELDS = (
    "objects",
    "max_contacts",
    "seed",
    "episodes_per_round",
    "keep_every",
    "random_episode_prob",
    "beta_range",
    "dagger_teacher_prob",
    "n_cells",
    "distance_scale_cells",
    "n_random_initial",
    "sigma_query",
    "env_kwargs",
)
_TRAIN_SHAPE = re.compile(r"random:(?:train:)?(\d+)")
#: How the learning rate runs through a round's fit (:attr:`DistillConfig.learning_rate_schedule`).
LEARNING_RATE_SCHEDULES = ("constant", "cosine")
#: The independent random streams of a run, each keyed further by round and index (:func:`run_generator`).
STREAMS = {"episode": 0, "split": 1, "batch": 2}


def run_generator(seed: int, stream: str, *keys: int) -> np.random.Generator:
    """The generator of one stream of a run (:data:`STREAMS`): ``SeedSequence(seed, spawn_key=(stream, *keys))``.

    Args:
        seed: the run's seed.
        stream: a key of :data:`STREAMS`.
        *keys: further keys: the round, then the episode or the gradient step.

    Returns:
        A generator that depends on these alone, not on what else the run drew before.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(STREAMS[stream], *keys)))


def train_family_shape(spec: str) -> int | None:
    """The shape number K of a train-family spec ``random:K`` (or ``random:train:K``), else None."""
    match = _TRAIN_SHAPE.fullmatch(spec)
    return None if match is None else int(match.group(1))


def _probability(name: str, value: Any) -> float:
    number = check_number(name, value, 0.0)
    if number > 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return number


def _positive_integers(name: str, value: Any, maximum: int | None = None) -> tuple[int, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise ValueError(f"{name} must be a non-empty list of positive integers, got {value!r}")
    return tuple(check_integer(f"{name}[{i}]", v, 1, maximum) for i, v in enumerate(value))


@dataclass(frozen=True)
class DistillConfig:
    """Everything a distillation run depends on; written to ``config.yml`` and read back by ``--resume``.

    Attributes:
        objects: training shapes, an object list of train-family shapes ``random:K``
            (``random:A-B`` ranges); each episode draws one uniformly.
        max_contacts: contacts per episode, in collection and evaluation alike.
        seed: the seed of everything: the net's initial weights, every episode
            (:func:`run_generator`), every batch and the evaluation episodes.
        rounds: round 0 clones the teacher, rounds 1, 2, ... are DAgger rounds.
        episodes_per_round: episodes collected per round.
        keep_every: one state in every ``keep_every`` steps is labelled and kept.
        random_episode_prob: the probability that an episode acts at uniform random cells.
        beta_range: in cloning, the teacher acts with probability beta ~ U(beta_range), else a
            random cell.
        dagger_teacher_prob: in DAgger rounds, the teacher acts with this probability, else the student.
        n_cells: cells per side of the grid (it must divide the query grid, and 4 must divide it).
        width: the U-Net's channels at full resolution.
        dilations: the dilations of its bottom convolutions.
        distance_scale_cells: the divisor of input channel 2 [cells].
        n_random_initial: contacts at random cells at an episode's start (teacher and student alike).
        sigma_query: the window of the local error [query points].
        learning_rate: Adam's, at the start of each round's fit.
        learning_rate_schedule: how it runs through a round's fit (:data:`LEARNING_RATE_SCHEDULES`):
            ``"constant"``, or ``"cosine"``, ``learning_rate * (1 + cos(pi * k / K)) / 2`` at step k
            of the round's K (annealed to nearly 0 at the end of every round).
        batch_size: states per gradient step.
        huber_beta_mm: the Huber loss's transition from quadratic to linear [mm].
        steps_per_round: gradient steps of each round; the last entry repeats.
        val_fraction: the fraction of a round's states held out of its fit, for its validation loss.
        channels_last: train with the channels-last memory format (faster on CPU).
        validation_objects: train-family shapes never trained on, which pick the round shipped.
        validation_runs: episodes per validation object (0: no selection, the last round ships).
        eval_objects: held-out objects, evaluated after every round and only reported.
        eval_runs: episodes per held-out object (0: none).
        torch_threads: torch's threads for the fit (collection and evaluation use one per worker).
        training_scan_method: how the collection's envs scan a training shape's benchmark surface,
            which the labels are read from (:data:`tactile_env.ground_truth.SCAN_METHODS`):
            ``"taps"``, the benchmark's per-tap scan (about 1.2 s a new shape), or
            ``"height_field"`` (about 20 ms; it differs from the per-tap scan at some mesh
            edges, tactile_env/vertical_tap.py). The evaluations always use the env's default.
        env_kwargs: further keyword arguments of every env (``ground_truth_spacing_m``, ...). The
            labels assume no contact noise.
        config_file: the hyperparameter file read.
        algo: always ``"distill"``.

    Raises:
        ValueError: a field out of range, an object list that breaks the rules of the module docstring.
    """

    objects: str
    max_contacts: int
    seed: int
    rounds: int
    episodes_per_round: int
    keep_every: int
    random_episode_prob: float
    beta_range: tuple[float, float]
    dagger_teacher_prob: float
    n_cells: int
    width: int
    dilations: tuple[int, ...]
    distance_scale_cells: float
    n_random_initial: int
    sigma_query: float
    learning_rate: float
    learning_rate_schedule: str
    batch_size: int
    huber_beta_mm: float
    steps_per_round: tuple[int, ...]
    val_fraction: float
    channels_last: bool
    training_scan_method: str
    validation_objects: tuple[str, ...]
    validation_runs: int
    eval_objects: tuple[str, ...] = DEFAULT_EVAL_OBJECTS
    eval_runs: int = 1
    torch_threads: int = 1
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    config_file: str = ""
    algo: str = ALGO

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)  # the checked value, of a builtin type

        if self.algo != ALGO:
            raise ValueError(f"algo must be {ALGO!r}, got {self.algo!r}")
        put("max_contacts", check_integer("max_contacts", self.max_contacts, 1, MAX_CONTACTS_LIMIT))
        for name, minimum in (
            ("seed", 0),
            ("rounds", 1),
            ("episodes_per_round", 1),
            ("keep_every", 1),
            ("width", 1),
            ("n_random_initial", 0),
            ("batch_size", 1),
            ("validation_runs", 0),
            ("eval_runs", 0),
            ("torch_threads", 1),
        ):
            put(name, check_integer(name, getattr(self, name), minimum))
        for name in ("random_episode_prob", "dagger_teacher_prob"):
            put(name, _probability(name, getattr(self, name)))
        beta = self.beta_range
        if isinstance(beta, str) or not isinstance(beta, Sequence) or len(beta) != 2:
            raise ValueError(f"beta_range must be two probabilities [low, high], got {beta!r}")
        low, high = (_probability(f"beta_range[{i}]", b) for i, b in enumerate(beta))
        if low > high:
            raise ValueError(f"beta_range must have low <= high, got {beta!r}")
        put("beta_range", (low, high))
        n = Workspace().query_grid_n  # the env's query grid (a workspace object is no YAML data)
        put("n_cells", check_integer("n_cells", self.n_cells, 4, n))
        if self.n_cells % 4 or n % self.n_cells:
            raise ValueError(f"n_cells must divide the query grid ({n}) and be a multiple of 4, got {self.n_cells}")
        put("dilations", _positive_integers("dilations", self.dilations, 16))
        put("steps_per_round", _positive_integers("steps_per_round", self.steps_per_round))
        for name in ("distance_scale_cells", "sigma_query", "learning_rate", "huber_beta_mm"):
            put(name, check_number(name, getattr(self, name), strictly_positive=True))
        fraction = check_number("val_fraction", self.val_fraction, 0.0)
        if fraction >= 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction!r}")
        put("val_fraction", fraction)
        put("channels_last", check_bool("channels_last", self.channels_last))
        check_choice("learning_rate_schedule", self.learning_rate_schedule, LEARNING_RATE_SCHEDULES)
        check_choice("training_scan_method", self.training_scan_method, SCAN_METHODS)
        if not isinstance(self.env_kwargs, Mapping) or {"object", "max_contacts", "scan_method"} & set(self.env_kwargs):
            raise ValueError(
                "env_kwargs must be a mapping without object, max_contacts and scan_method (they are fields:"
                " training_scan_method for the collection's scans)"
            )
        put("env_kwargs", dict(self.env_kwargs))
        self._check_objects()

    def _check_objects(self) -> None:
        training = expand_object_specs(self.objects, allow_families=False)
        outside = [spec for spec in training if train_family_shape(spec) is None]
        if outside:
            raise ValueError(
                f"distill trains on train-family shapes random:K only (random:A-B for a range), got {outside[:5]}"
            )
        validation = tuple(expand_object_specs(list(self.validation_objects))) if self.validation_objects else ()
        outside = [spec for spec in validation if train_family_shape(spec) is None]
        if outside:
            raise ValueError(f"validation_objects must be train-family shapes random:K, got {outside[:5]}")
        shapes = {train_family_shape(spec) for spec in training}
        shared = sorted(spec for spec in validation if train_family_shape(spec) in shapes)
        if shared:
            raise ValueError(f"validation_objects must not be trained on; {shared[:5]} are among the objects")
        held_out = tuple(expand_object_specs(list(self.eval_objects))) if self.eval_objects else ()
        known = shapes | {train_family_shape(spec) for spec in validation}
        shared = sorted(spec for spec in held_out if train_family_shape(spec) in known)
        if shared:
            raise ValueError(f"eval_objects are held out: {shared[:5]} are training or validation shapes")
        object.__setattr__(self, "validation_objects", validation)
        object.__setattr__(self, "eval_objects", held_out)

    @property
    def training_objects(self) -> list[str]:
        """The training shapes, one spec each."""
        return expand_object_specs(self.objects)

    def steps_of_round(self, round_index: int) -> int:
        """The gradient steps of round ``round_index`` (``steps_per_round``'s last entry repeats)."""
        return self.steps_per_round[min(round_index, len(self.steps_per_round) - 1)]

    def learning_rate_at(self, round_index: int, step: int) -> float:
        """Adam's learning rate at gradient step ``step`` (from 0) of round ``round_index``'s fit."""
        if self.learning_rate_schedule == "constant":
            return self.learning_rate
        return self.learning_rate * 0.5 * (1.0 + math.cos(math.pi * step / self.steps_of_round(round_index)))

    @property
    def report_contacts(self) -> tuple[int, ...]:
        """The contact counts of the evaluation's RMSE: :data:`REPORT_CONTACTS` up to ``max_contacts``, and it."""
        return tuple(sorted({c for c in REPORT_CONTACTS if c <= self.max_contacts} | {self.max_contacts}))

    def collection_digest(self) -> str:
        """A hash of the fields that change what is collected, which every shard carries."""
        data = {name: getattr(self, name) for name in _COLLECTION_FIELDS}
        if self.training_scan_method != "taps":
            # Only another method enters the digest, so the shards of earlier runs keep theirs.
            data["training_scan_method"] = self.training_scan_method
        return hashlib.sha256(json.dumps(data, sort_keys=True, default=repr).encode()).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain YAML data (lists, dicts), as ``config.yml`` holds them."""
        data = dataclasses.asdict(self)
        for name, value in data.items():
            if isinstance(value, tuple):
                data[name] = list(value)
        data["env_kwargs"] = dict(self.env_kwargs)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DistillConfig:
        """The config of :meth:`to_dict`'s data (other keys, such as ``provenance``, are ignored).

        Raises:
            ValueError: a missing or bad field.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        values = {key: value for key, value in data.items() if key in names}
        # Runs made before these were fields trained with a constant rate on per-tap scans.
        values.setdefault("learning_rate_schedule", "constant")
        values.setdefault("training_scan_method", "taps")
        missing = sorted({f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING} - set(values))
        if missing:
            raise ValueError(f"a distill config needs {', '.join(missing)}")
        for name in ("beta_range", "dilations", "steps_per_round", "validation_objects", "eval_objects"):
            if isinstance(values.get(name), list):
                values[name] = tuple(values[name])
        return cls(**values)


def file_keys() -> tuple[str, ...]:
    """The keys a distill hyperparameter file must give (besides ``env_kwargs``)."""
    return tuple(f.name for f in dataclasses.fields(DistillConfig) if f.name not in (*_NOT_IN_FILE, "env_kwargs"))


def resolve(
    *,
    config_file: str | Path | None = None,
    objects: str | None = None,
    max_contacts: int | None = None,
    seed: int = 0,
    rounds: int | None = None,
    eval_objects: Sequence[str] = DEFAULT_EVAL_OBJECTS,
    torch_threads: int = 1,
) -> DistillConfig:
    """The config of a run: the file's section, overridden by the arguments that are not None.

    Args:
        config_file: the hyperparameter file; None is :data:`DEFAULT_CONFIG_FILE`.
        objects: training objects; None: the file's ``env_kwargs.object``.
        max_contacts: contacts per episode; None: the file's ``env_kwargs.max_contacts``.
        seed: the run's seed.
        rounds: None: the file's.
        eval_objects: held-out objects, reported after every round; empty for none.
        torch_threads: torch's threads for the fit.

    Returns:
        The checked config.

    Raises:
        FileNotFoundError: the hyperparameter file is missing.
        ValueError: a bad file or value.
    """
    path = Path(config_file) if config_file is not None else DEFAULT_CONFIG_FILE
    section = load_hyperparams(path)
    expected = {*file_keys(), "env_kwargs"}
    missing, unknown = sorted(expected - set(section)), sorted(set(section) - expected)
    if missing or unknown:
        raise ValueError(f"{path}: missing key(s) {missing}, unknown key(s) {unknown}; the keys are {sorted(expected)}")
    env_kwargs = dict(section["env_kwargs"] or {})
    file_objects = env_kwargs.pop("object", None)
    file_max_contacts = env_kwargs.pop("max_contacts", None)
    values = {key: section[key] for key in file_keys()}
    validation = values.pop("validation_objects")
    if rounds is not None:
        values["rounds"] = rounds
    objects = objects if objects is not None else file_objects
    max_contacts = max_contacts if max_contacts is not None else file_max_contacts
    if objects is None or max_contacts is None:
        raise ValueError(f"{path}: env_kwargs must give object and max_contacts (or pass --objects, --max-contacts)")
    return DistillConfig(
        objects=str(objects),
        max_contacts=max_contacts,
        seed=seed,
        validation_objects=tuple(expand_object_specs(validation)) if validation else (),
        eval_objects=tuple(eval_objects),
        torch_threads=torch_threads,
        env_kwargs=env_kwargs,
        config_file=str(path),
        **values,
    )
