"""Training configurations: rl-zoo3-style hyperparameter files and the resolved config of a run.

A hyperparameter file is YAML keyed by env id, as rl-zoo3 keeps them::

    TactileExplore-v0:
      policy: MultiInputPolicy
      n_timesteps: 100000          # default of --timesteps
      n_envs: 2                    # default of --n-envs
      learning_rate: 3.0e-4        # or "lin_3e-4", rl-zoo3's linear schedule
      policy_kwargs: "dict(features_extractor_class=get_class_by_name('train.features.TactileExtractor'))"
      env_kwargs: {max_contacts: 150}

``policy_kwargs`` is either a string, evaluated as rl-zoo3 does (names available:
``dict``, ``nn``, ``get_class_by_name`` and the extractor classes ``TactileExtractor``,
``CombinedExtractor``), or a mapping whose ``features_extractor_class`` is a name of
:data:`train.features.FEATURE_EXTRACTORS` (``tactile``, ``combined``) or a dotted class path
and whose ``activation_fn`` is a name of :data:`ACTIVATIONS`. The file's strings are kept
as they are in the run's ``config.yml``; they are resolved into objects only when the model
is built (:func:`algo_kwargs`).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from torch import nn

from train.features import FEATURE_EXTRACTORS

ENV_ID = "TactileExplore-v0"
_SHAPE_RANGE = re.compile(r"(?P<family>random|random-test):(?P<first>\d+)-(?P<last>\d+)")
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"

#: The algorithms ``--algo`` accepts.
ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}

#: Names a mapping ``policy_kwargs`` may give as ``activation_fn``.
ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}

#: Keys of a hyperparameter file that are not arguments of the algorithm.
RUN_KEYS = ("n_timesteps", "n_envs", "env_kwargs", "policy")

#: Keys of a hyperparameter file that only give defaults of :class:`TrainConfig` fields.
FILE_DEFAULT_KEYS = ("n_timesteps", "n_envs", "env_kwargs")

#: rl-zoo3 keys this trainer does not implement; a file using them is refused, not half-followed.
UNSUPPORTED_KEYS = ("normalize", "frame_stack", "env_wrapper", "vec_env_wrapper", "callback", "monitor_kwargs")

#: Hyperparameters that may be rl-zoo3 schedule strings such as "lin_3e-4".
SCHEDULE_KEYS = ("learning_rate", "clip_range")

#: Held-out evaluation objects: shapes of the procedural test family and the paper's six.
DEFAULT_EVAL_OBJECTS: tuple[str, ...] = (
    *(f"random-test:{k}" for k in range(5)),
    "arch",
    "sawtooth",
    "wave",
    "ridge",
    "block",
    "rounded_block",
)


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on; written to ``config.yml`` and read back by ``--resume``.

    Attributes:
        algo: a key of :data:`ALGOS`.
        objects: training objects, comma-separated env object specs; more than one is drawn
            uniformly per episode (see :class:`train.envs.ObjectSampler`).
        max_contacts: contacts per episode.
        n_envs: parallel envs (SubprocVecEnv when > 1).
        seed: seed of the model, the envs (env i gets seed + i) and the evaluation.
        timesteps: total env steps of the run (a resumed run trains up to this total).
        hyperparams: the env-id section of the hyperparameter file, as written there.
        config_file: where ``hyperparams`` came from.
        eval_objects: held-out objects of the evaluation callback; empty for none.
        eval_freq: env steps between evaluations; 0 for none.
        checkpoint_freq: env steps between checkpoints.
        torch_threads: threads of torch in the training process.
    """

    algo: str
    objects: str
    max_contacts: int
    n_envs: int
    seed: int
    timesteps: int
    hyperparams: Mapping[str, Any]
    config_file: str = ""
    eval_objects: tuple[str, ...] = DEFAULT_EVAL_OBJECTS
    eval_freq: int = 10_000
    checkpoint_freq: int = 10_000
    torch_threads: int = 1
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        for name in ("max_contacts", "n_envs", "timesteps", "checkpoint_freq", "torch_threads"):
            check_positive(name, getattr(self, name))
        for name in ("seed", "eval_freq"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
        if not object_specs(self.objects):
            raise ValueError(f"objects must name at least one object spec, got {self.objects!r}")
        unsupported = sorted(set(self.hyperparams) & set(UNSUPPORTED_KEYS))
        if unsupported:
            raise ValueError(f"hyperparameter(s) {', '.join(unsupported)} are not supported by train; drop them")
        unknown = sorted(set(self.hyperparams) - set(RUN_KEYS) - set(algo_parameters(self.algo)))
        if unknown:
            raise ValueError(
                f"unknown hyperparameter(s) {', '.join(unknown)} for {self.algo}; allowed: "
                f"{', '.join(RUN_KEYS + algo_parameters(self.algo))}"
            )

    @property
    def algo_class(self) -> type[BaseAlgorithm]:
        return ALGOS[self.algo]

    def make_env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of every training env (the object comes from ``objects``)."""
        return {**self.env_kwargs, "max_contacts": self.max_contacts}

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["hyperparams"] = dict(self.hyperparams)
        data["eval_objects"] = list(self.eval_objects)
        data["env_kwargs"] = dict(self.env_kwargs)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        values = {key: value for key, value in data.items() if key in names}
        values["eval_objects"] = tuple(values.get("eval_objects", ()))
        return cls(**values)


def check_positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


def object_specs(objects: str) -> list[str]:
    """The comma-separated object specs of ``objects``, stripped, empty entries refused.

    ``random:A-B`` / ``random-test:A-B`` stand for the fixed shapes A to B (inclusive) of the
    family, ``random:A`` ... ``random:B``: a pool whose ground truths are computed once (a fresh
    shape per episode, ``random``, costs a ground-truth scan at every reset).
    """
    specs: list[str] = []
    for spec in (entry.strip() for entry in str(objects).split(",")):
        if not spec:
            raise ValueError(f"empty entry in the object list {objects!r}")
        pool = _SHAPE_RANGE.fullmatch(spec)
        if pool is None:
            specs.append(spec)
            continue
        first, last = int(pool["first"]), int(pool["last"])
        if last < first:
            raise ValueError(f"empty shape range {spec!r}: {last} < {first}")
        specs.extend(f"{pool['family']}:{k}" for k in range(first, last + 1))
    return specs


def algo_parameters(algo: str) -> tuple[str, ...]:
    """Keyword arguments of the algorithm's constructor, other than ``policy`` and ``env``."""
    parameters = inspect.signature(ALGOS[algo].__init__).parameters
    return tuple(name for name in parameters if name not in ("self", "policy", "env"))


def default_config_file(algo: str) -> Path:
    return HYPERPARAMS_DIR / f"{algo}.yml"


def load_hyperparams(path: str | Path, env_id: str = ENV_ID) -> dict[str, Any]:
    """The ``env_id`` section of an rl-zoo3-style YAML file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"hyperparameter file {path} does not exist")
    with path.open() as stream:
        content = yaml.safe_load(stream)
    if not isinstance(content, dict) or env_id not in content:
        found = ", ".join(map(str, content)) if isinstance(content, dict) else "no mapping"
        raise ValueError(f"{path} has no top-level key {env_id!r} (found: {found})")
    section = content[env_id]
    if not isinstance(section, dict):
        raise ValueError(f"{path}: {env_id} must map hyperparameter names to values, got {section!r}")
    return dict(section)


def get_class_by_name(name: str) -> type:
    """The class at dotted path ``name`` ("package.module.Class")."""
    module_name, _, class_name = name.rpartition(".")
    if not module_name:
        raise ValueError(f"expected a dotted class path such as 'train.features.TactileExtractor', got {name!r}")
    return getattr(importlib.import_module(module_name), class_name)


def resolve_policy_kwargs(value: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """``policy_kwargs`` of a file (an rl-zoo3 string or a mapping) as keyword arguments of the policy."""
    if value is None:
        return {}
    if isinstance(value, str):
        names: dict[str, Any] = {"dict": dict, "nn": nn, "get_class_by_name": get_class_by_name}
        names.update({cls.__name__: cls for cls in FEATURE_EXTRACTORS.values()})
        try:
            value = eval(value, {"__builtins__": {}}, names)  # rl-zoo3 evaluates these strings too
        except Exception as error:
            raise ValueError(f"could not evaluate policy_kwargs {value!r}: {error}") from error
    if not isinstance(value, Mapping):
        raise ValueError(f"policy_kwargs must be a mapping or a string that evaluates to one, got {value!r}")
    kwargs = dict(value)
    extractor = kwargs.get("features_extractor_class")
    if isinstance(extractor, str):
        if extractor in FEATURE_EXTRACTORS:
            kwargs["features_extractor_class"] = FEATURE_EXTRACTORS[extractor]
        elif "." in extractor:
            kwargs["features_extractor_class"] = get_class_by_name(extractor)
        else:
            raise ValueError(
                f"features_extractor_class must be one of {', '.join(FEATURE_EXTRACTORS)} or a dotted class path, "
                f"got {extractor!r}"
            )
    activation = kwargs.get("activation_fn")
    if isinstance(activation, str):
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation_fn must be one of {', '.join(ACTIVATIONS)}, got {activation!r}")
        kwargs["activation_fn"] = ACTIVATIONS[activation]
    return kwargs


def linear_schedule(initial_value: float) -> Callable[[float], float]:
    """rl-zoo3's "lin_X": X at the start, falling linearly to 0 at the end (SB3's progress_remaining)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial_value

    return schedule


def _schedule(name: str, value: Any) -> Any:
    if not isinstance(value, str):
        return value
    kind, _, number = value.partition("_")
    try:
        initial_value = float(number)
    except ValueError:
        initial_value = None
    if kind != "lin" or initial_value is None:
        raise ValueError(f"{name} must be a number or a schedule 'lin_<initial value>', got {value!r}")
    return linear_schedule(initial_value)


def algo_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The keyword arguments of the algorithm's constructor (policy included, env excluded)."""
    kwargs = {key: value for key, value in config.hyperparams.items() if key not in RUN_KEYS}
    kwargs["policy"] = config.hyperparams.get("policy", "MultiInputPolicy")
    kwargs["policy_kwargs"] = resolve_policy_kwargs(kwargs.get("policy_kwargs"))
    for key in SCHEDULE_KEYS:
        if key in kwargs:
            kwargs[key] = _schedule(key, kwargs[key])
    kwargs["seed"] = config.seed
    return kwargs


def resolve(
    algo: str,
    *,
    config_file: str | Path | None = None,
    objects: str | None = None,
    max_contacts: int | None = None,
    n_envs: int | None = None,
    timesteps: int | None = None,
    seed: int = 0,
    **settings: Any,
) -> TrainConfig:
    """The config of a run: the file's section, overridden by the arguments that are not None.

    ``env_kwargs`` of the file supply the defaults of ``objects`` (its ``object``, else
    "random") and ``max_contacts`` (else 150); the file's ``n_envs`` and ``n_timesteps`` those of
    ``n_envs`` (else 1) and ``timesteps``. ``settings`` are further :class:`TrainConfig` fields.
    """
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {', '.join(ALGOS)}, got {algo!r}")
    path = Path(config_file) if config_file is not None else default_config_file(algo)
    hyperparams = load_hyperparams(path)
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    file_objects = env_kwargs.pop("object", "random")
    file_max_contacts = env_kwargs.pop("max_contacts", 150)
    file_timesteps = hyperparams.get("n_timesteps")
    if timesteps is None and file_timesteps is None:
        raise ValueError(f"give --timesteps: {path} has no n_timesteps")
    return TrainConfig(
        algo=algo,
        objects=objects if objects is not None else file_objects,
        max_contacts=max_contacts if max_contacts is not None else file_max_contacts,
        n_envs=n_envs if n_envs is not None else int(hyperparams.get("n_envs", 1)),
        seed=seed,
        timesteps=timesteps if timesteps is not None else int(float(file_timesteps)),
        # The resolved values replace the file's defaults, so that config.yml says each thing once.
        hyperparams={key: value for key, value in hyperparams.items() if key not in FILE_DEFAULT_KEYS},
        config_file=str(path),
        env_kwargs=env_kwargs,
        **settings,
    )
