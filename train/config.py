"""Training configurations: rl-zoo3-style hyperparameter files and the resolved config of a run.

A hyperparameter file is YAML keyed by env id, as rl-zoo3 keeps them::

    TactileExplore-v0:
      policy: MultiInputPolicy
      n_timesteps: 100000          # default of --timesteps
      n_envs: 2                    # default of --n-envs
      learning_rate: 3.0e-4        # or "lin_3e-4", rl-zoo3's linear schedule
      policy_kwargs: "dict(features_extractor_class=get_class_by_name('agents.tactile_extractor.TactileExtractor'))"
      env_kwargs: {max_contacts: 150}

``policy_kwargs`` is either an rl-zoo3 string or a mapping. rl-zoo3 ``eval``-s its strings;
here :func:`read_policy_kwargs_string` reads them with :mod:`ast` and accepts data only
(``dict(key=value, ...)``, ``{...}``, lists, tuples, numbers, strings, True/False/None) plus
three kinds of names: ``nn.<Activation>`` for the classes of
:data:`agents.sb3_classes.ACTIVATIONS`, ``get_class_by_name('<path>')`` for the paths of
:data:`EXTRACTOR_CLASS_PATHS`, and the extractor classes ``TactileExtractor``,
``CombinedExtractor``. Nothing else can be reached (``get_class_by_name('os.system')`` is
refused), so a hyperparameter file runs no code. A mapping's ``features_extractor_class`` is a
name of :data:`agents.sb3_classes.FEATURE_EXTRACTORS` (``tactile``, ``combined``) or one of
those class paths, its ``activation_fn`` a name of :data:`agents.sb3_classes.ACTIVATIONS`. The
file's strings are kept as they are in the run's ``config.yml``; they are resolved into objects
only when the model is built (:func:`algo_kwargs`).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from torch import nn

from agents.sb3_classes import ACTIVATIONS, ALGOS, FEATURE_EXTRACTORS
from agents.tactile_extractor import TactileExtractor
from tactile_env.env import MAX_CONTACTS_LIMIT
from tactile_env.objects import expand_object_specs
from tactile_env.validation import check_choice, check_integer

ENV_ID = "TactileExplore-v0"
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"

#: The paths of extractors at their home before they moved to agents/ (issue 11), which run
#: configs and hyperparameter files written before name; kept for one release, with train/features.py.
LEGACY_EXTRACTOR_CLASS_PATHS: dict[str, type] = {"train.features.TactileExtractor": TactileExtractor}

#: The only classes ``get_class_by_name`` reaches: this project's feature extractors, by dotted path.
EXTRACTOR_CLASS_PATHS: dict[str, type] = {
    **{f"{cls.__module__}.{cls.__qualname__}": cls for cls in FEATURE_EXTRACTORS.values()},
    **LEGACY_EXTRACTOR_CLASS_PATHS,
}

#: Most env steps between two checkpoints when ``checkpoint_freq`` is left to its default.
MAX_DEFAULT_CHECKPOINT_FREQ = 10_000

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
        algo: A key of :data:`agents.sb3_classes.ALGOS`.
        objects: Training objects, an object list of :func:`tactile_env.objects.expand_object_specs`
            (comma-separated specs, ``random:A-B`` ranges); more than one is drawn uniformly per
            episode (see :class:`train.envs.ObjectSampler`).
        max_contacts: Contacts per episode.
        n_envs: Parallel envs (SubprocVecEnv when > 1).
        seed: Seed of the model, the envs (env i gets seed + i) and the evaluation.
        timesteps: Total env steps of the run (a resumed run trains up to this total).
        hyperparams: The env-id section of the hyperparameter file, as written there.
        config_file: Where ``hyperparams`` came from.
        eval_objects: Held-out objects of the evaluation callback; empty for none.
        eval_freq: Env steps between evaluations; 0 for none.
        checkpoint_freq: Env steps between checkpoints; ``None`` (the default) scales it to the
            run, see :attr:`checkpoint_interval_steps`.
        torch_threads: Threads of torch in the training process.
        env_kwargs: Keyword arguments of every env, besides ``object`` and ``max_contacts``.

    Raises:
        ValueError: A field out of range, an empty or malformed object list, or a
            hyperparameter that the algorithm does not take or that train does not support.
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
    checkpoint_freq: int | None = None
    torch_threads: int = 1
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice("algo", self.algo, ALGOS)
        minimums = {"max_contacts": 1, "n_envs": 1, "timesteps": 1, "torch_threads": 1, "seed": 0, "eval_freq": 0}
        if self.checkpoint_freq is not None:
            minimums["checkpoint_freq"] = 1
        for name, minimum in minimums.items():
            # As a builtin int: a numpy integer would not write to config.yml.
            maximum = MAX_CONTACTS_LIMIT if name == "max_contacts" else None
            object.__setattr__(self, name, check_integer(name, getattr(self, name), minimum, maximum))
        expand_object_specs(self.objects)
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
        """The SB3 class of :attr:`algo` (PPO, SAC)."""
        return ALGOS[self.algo]

    @property
    def rollout_steps(self) -> int:
        """Env steps (all envs together) between two updates of an on-policy algorithm (PPO's
        ``n_steps * n_envs``); ``n_envs`` for an off-policy one, which may update at every step."""
        parameters = inspect.signature(self.algo_class.__init__).parameters
        if "n_steps" not in parameters:
            return self.n_envs
        return int(self.hyperparams.get("n_steps", parameters["n_steps"].default)) * self.n_envs

    @property
    def checkpoint_interval_steps(self) -> int:
        """Env steps between checkpoints: ``checkpoint_freq``, else
        ``min(10 000, max(timesteps // 10, rollout_steps))``: about ten checkpoints per run, never
        more than one per update (the model only changes then) and never fewer than one per
        10 000 steps. A 1024-step run of ``ppo.yml`` (512-step rollouts) saves one at 512 steps."""
        if self.checkpoint_freq is not None:
            return self.checkpoint_freq
        return min(MAX_DEFAULT_CHECKPOINT_FREQ, max(self.timesteps // 10, self.rollout_steps))

    def make_env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of every training env (the object comes from ``objects``)."""
        return {**self.env_kwargs, "max_contacts": self.max_contacts}

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain YAML data (lists, dicts), as ``config.yml`` holds them."""
        data = dataclasses.asdict(self)
        data["hyperparams"] = dict(self.hyperparams)
        data["eval_objects"] = list(self.eval_objects)
        data["env_kwargs"] = dict(self.env_kwargs)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """The config of :meth:`to_dict`'s data (other keys, such as ``provenance``, are ignored).

        Args:
            data: The content of a ``config.yml``.

        Returns:
            The config, checked as any other.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        values = {key: value for key, value in data.items() if key in names}
        values["eval_objects"] = tuple(values.get("eval_objects", ()))
        return cls(**values)


def algo_parameters(algo: str) -> tuple[str, ...]:
    """Keyword arguments of the algorithm's constructor, other than ``policy`` and ``env``.

    Args:
        algo: A key of :data:`agents.sb3_classes.ALGOS`.

    Returns:
        Their names, in the constructor's order.
    """
    parameters = inspect.signature(ALGOS[algo].__init__).parameters
    return tuple(name for name in parameters if name not in ("self", "policy", "env"))


def default_config_file(algo: str) -> Path:
    """The shipped hyperparameter file of ``algo``, ``train/hyperparams/<algo>.yml``."""
    return HYPERPARAMS_DIR / f"{algo}.yml"


def load_hyperparams(path: str | Path, env_id: str = ENV_ID) -> dict[str, Any]:
    """The ``env_id`` section of an rl-zoo3-style YAML file.

    Args:
        path: The file.
        env_id: Its top-level key to read.

    Returns:
        The section, hyperparameter names to values as written.

    Raises:
        FileNotFoundError: There is no file at ``path``.
        ValueError: The file has no such section, or it is not a mapping.
    """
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
    """The feature extractor at dotted path ``name``; only :data:`EXTRACTOR_CLASS_PATHS` are reachable.

    rl-zoo3's namesake imports any module; this one imports nothing, so that a config cannot
    name ``os.system`` or a module whose import runs code.

    Args:
        name: A dotted class path, e.g. ``agents.tactile_extractor.TactileExtractor``.

    Returns:
        The class.

    Raises:
        ValueError: ``name`` is not one of :data:`EXTRACTOR_CLASS_PATHS`.
    """
    if not isinstance(name, str) or name not in EXTRACTOR_CLASS_PATHS:
        raise ValueError(
            f"get_class_by_name reaches only the feature extractors {', '.join(map(repr, EXTRACTOR_CLASS_PATHS))}, "
            f"got {name!r}"
        )
    return EXTRACTOR_CLASS_PATHS[name]


#: The bare names an rl-zoo3 ``policy_kwargs`` string may use (rl-zoo3 has them in scope too).
_STRING_NAMES: dict[str, type] = {cls.__name__: cls for cls in FEATURE_EXTRACTORS.values()}
_NN_ACTIVATIONS: dict[str, type[nn.Module]] = {cls.__name__: cls for cls in ACTIVATIONS.values()}
_ALLOWED_IN_STRINGS = (
    "dict(key=value, ...) and {'key': value} mappings, lists, tuples, numbers, strings, True, False, None, "
    f"nn.<activation> ({', '.join(_NN_ACTIVATIONS)}), get_class_by_name('<path>') with a path of "
    f"{', '.join(EXTRACTOR_CLASS_PATHS)}, and the names {', '.join(_STRING_NAMES)}"
)


def read_policy_kwargs_string(text: str) -> Any:
    """The value of an rl-zoo3 ``policy_kwargs`` string, read without evaluating it.

    Only data and the names listed in the module docstring are accepted; anything else (a call
    of another function, an attribute walk such as ``().__class__``, ``__import__``, a lambda,
    an operator other than a sign) is a ValueError that says what is allowed.

    Args:
        text: The string, e.g. ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``.

    Returns:
        Its value, with the names resolved into classes.

    Raises:
        ValueError: The text is no expression, or holds anything but what is allowed.
    """
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError, RecursionError) as error:
        raise ValueError(f"policy_kwargs {text!r} is not an expression: {error}") from None
    return _read_node(tree.body, text)


def _read_node(node: ast.expr, text: str) -> Any:
    if isinstance(node, ast.Constant) and (node.value is None or isinstance(node.value, bool | int | float | str)):
        return node.value
    if (
        isinstance(node, ast.UnaryOp)
        and isinstance(node.op, ast.USub | ast.UAdd)
        and isinstance(node.operand, ast.Constant)
        and isinstance(node.operand.value, int | float)
        and not isinstance(node.operand.value, bool)
    ):
        return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
    if isinstance(node, ast.List | ast.Tuple) and not any(isinstance(e, ast.Starred) for e in node.elts):
        values = [_read_node(element, text) for element in node.elts]
        return values if isinstance(node, ast.List) else tuple(values)
    if isinstance(node, ast.Dict):
        # string keys only (a ** entry has the key None)
        keys = [key.value for key in node.keys if isinstance(key, ast.Constant) and isinstance(key.value, str)]
        if len(keys) == len(node.keys):
            return {key: _read_node(value, text) for key, value in zip(keys, node.values, strict=True)}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
        if node.func.id == "dict" and not node.args and all(keyword.arg is not None for keyword in node.keywords):
            return {keyword.arg: _read_node(keyword.value, text) for keyword in node.keywords}
        if (
            node.func.id == "get_class_by_name"
            and not node.keywords
            and len(node.args) == 1
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            return get_class_by_name(node.args[0].value)
    if (
        isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id == "nn"
        and node.attr in _NN_ACTIVATIONS
    ):
        return _NN_ACTIVATIONS[node.attr]
    if isinstance(node, ast.Name) and node.id in _STRING_NAMES:
        return _STRING_NAMES[node.id]
    raise ValueError(f"policy_kwargs {text!r}: {ast.unparse(node)!r} is not allowed; allowed: {_ALLOWED_IN_STRINGS}")


def resolve_policy_kwargs(value: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """``policy_kwargs`` of a file as keyword arguments of the policy.

    Args:
        value: An rl-zoo3 string (:func:`read_policy_kwargs_string`), a mapping whose
            ``features_extractor_class`` and ``activation_fn`` may be names, or None.

    Returns:
        The keyword arguments, classes in place of names; empty for None.

    Raises:
        ValueError: A string that is not allowed, a value that is no mapping, or an unknown name.
    """
    if value is None:
        return {}
    if isinstance(value, str):
        value = read_policy_kwargs_string(value)
    if not isinstance(value, Mapping):
        raise ValueError(f"policy_kwargs must be a mapping or a string that reads as one, got {value!r}")
    kwargs = dict(value)
    extractor = kwargs.get("features_extractor_class")
    if isinstance(extractor, str):
        if extractor in FEATURE_EXTRACTORS:
            kwargs["features_extractor_class"] = FEATURE_EXTRACTORS[extractor]
        elif extractor in EXTRACTOR_CLASS_PATHS:
            kwargs["features_extractor_class"] = EXTRACTOR_CLASS_PATHS[extractor]
        else:
            raise ValueError(
                f"features_extractor_class must be one of {', '.join(FEATURE_EXTRACTORS)} or a class path of "
                f"{', '.join(EXTRACTOR_CLASS_PATHS)}, got {extractor!r}"
            )
    activation = kwargs.get("activation_fn")
    if isinstance(activation, str):
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation_fn must be one of {', '.join(ACTIVATIONS)}, got {activation!r}")
        kwargs["activation_fn"] = ACTIVATIONS[activation]
    return kwargs


def linear_schedule(initial_value: float) -> Callable[[float], float]:
    """rl-zoo3's "lin_X": X at the start, falling linearly to 0 at the end.

    Args:
        initial_value: X.

    Returns:
        The schedule, a function of SB3's ``progress_remaining`` (1 at the start, 0 at the end).
    """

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
    """The keyword arguments of the algorithm's constructor (policy included, env excluded).

    Args:
        config: The run's config.

    Returns:
        Its hyperparameters with ``policy_kwargs`` and the schedules resolved, and its seed.

    Raises:
        ValueError: A ``policy_kwargs`` or a schedule that cannot be resolved.
    """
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
    ``n_envs`` (else 1) and ``timesteps``.

    Args:
        algo: A key of :data:`agents.sb3_classes.ALGOS`.
        config_file: The hyperparameter file; None is the shipped one of ``algo``.
        objects: Training objects (an object list); None: the file's.
        max_contacts: Contacts per episode; None: the file's.
        n_envs: Parallel envs; None: the file's.
        timesteps: Total env steps; None: the file's ``n_timesteps``.
        seed: The run's seed.
        **settings: Further :class:`TrainConfig` fields.

    Returns:
        The checked config.

    Raises:
        FileNotFoundError: The hyperparameter file is missing.
        ValueError: An unknown algorithm, a bad file or value, or no ``timesteps`` anywhere.
    """
    check_choice("algo", algo, ALGOS)
    path = Path(config_file) if config_file is not None else default_config_file(algo)
    hyperparams = load_hyperparams(path)
    env_kwargs = dict(hyperparams.get("env_kwargs") or {})
    file_objects = env_kwargs.pop("object", "random")
    file_max_contacts = env_kwargs.pop("max_contacts", 150)
    if timesteps is None:
        file_timesteps = hyperparams.get("n_timesteps")
        if file_timesteps is None:
            raise ValueError(f"give --timesteps: {path} has no n_timesteps")
        timesteps = int(float(file_timesteps))
    return TrainConfig(
        algo=algo,
        objects=objects if objects is not None else file_objects,
        max_contacts=max_contacts if max_contacts is not None else file_max_contacts,
        n_envs=n_envs if n_envs is not None else int(hyperparams.get("n_envs", 1)),
        seed=seed,
        timesteps=timesteps,
        # The resolved values replace the file's defaults, so that config.yml says each thing once.
        hyperparams={key: value for key, value in hyperparams.items() if key not in FILE_DEFAULT_KEYS},
        config_file=str(path),
        env_kwargs=env_kwargs,
        **settings,
    )
