"""Policy files that run no code when loaded: ``NAME.pt`` (weights) beside ``NAME.json`` (how to rebuild).

A stable-baselines3 ``.zip`` stores the spaces, schedules and classes of a model as pickles
(cloudpickle): loading one runs whatever code the file names. This format holds data only:

- ``NAME.pt``: the policy's ``state_dict`` (tensors by name), written by :func:`torch.save` and
  read with ``torch.load(..., weights_only=True)``, whose unpickler builds tensors and plain
  containers and refuses anything else;
- ``NAME.json``: the algorithm, the observation and action spaces (Box bounds, shapes,
  dtypes), the policy's constructor arguments with classes given by name
  (:data:`agents.sb3_classes.ACTIVATIONS`, :data:`agents.sb3_classes.FEATURE_EXTRACTORS`),
  ``max_contacts``, the env steps trained, the versions that wrote it and the SHA-256 of
  ``NAME.pt``.

:func:`load_policy` reads the JSON as untrusted input: every field is checked, the policy is
rebuilt from allowlisted parts only, and the weights must match it in names, shapes and
dtypes and be finite. The policy decides exactly as the model it was exported from (same
modules, same weights, SB3's own ``predict``). It is for acting only: resuming training needs
the SB3 zip (optimizer state, schedules). :func:`save_policy` writes the pair
(``python -m train`` and ``python -m train.export`` call it).

SB3 zips themselves are read by :func:`load_sb3_model`, for trusted files only.

Needs the optional ``train`` extra (torch, stable-baselines3): :mod:`agents` does not import
this module; :class:`agents.learned.LearnedAgent` does, when it loads a policy.
"""

from __future__ import annotations

import hashlib
import inspect
import io
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy

import tactile_env
from agents.policy_paths import config_path, run_config_files
from agents.sb3_classes import ACTIVATIONS, ALGOS, FEATURE_EXTRACTORS, POLICY_CLASSES
from tactile_env.disk_cache import write_atomically

FORMAT = "tactile-explore-policy"
FORMAT_VERSION = 1

#: Constructor arguments not written: the spaces have their own entries, and the learning rate
#: and optimizer only matter for training.
_NOT_WRITTEN = ("self", "observation_space", "action_space", "lr_schedule", "optimizer_class", "optimizer_kwargs")

#: Arguments that hold a class, written by name, and the classes each may name.
_CLASS_ARGUMENTS: dict[str, Mapping[str, type]] = {
    "activation_fn": ACTIVATIONS,
    "features_extractor_class": FEATURE_EXTRACTORS,
}

_DTYPES = ("uint8", "float32", "float64")


def policy_arguments(algo: str) -> tuple[str, ...]:
    """The constructor arguments of the algorithm's policy that a policy file may give.

    Args:
        algo: A key of :data:`agents.sb3_classes.POLICY_CLASSES`.

    Returns:
        The names of the arguments, in the constructor's order.
    """
    parameters = inspect.signature(POLICY_CLASSES[algo].__init__).parameters
    return tuple(name for name in parameters if name not in _NOT_WRITTEN)


@dataclass(frozen=True)
class LoadedPolicy:
    """A policy read by :func:`load_policy`.

    Attributes:
        policy: The SB3 policy, on the CPU, in evaluation mode; ``policy.predict`` acts.
        algo: "ppo" or "sac".
        spec: The file's JSON content.
    """

    policy: BasePolicy
    algo: str
    spec: Mapping[str, Any]


# -- writing ------------------------------------------------------------------------------


def save_policy(model: BaseAlgorithm, path: str | Path) -> Path:
    """Write the policy of ``model`` to ``path`` (``NAME.pt``) and ``NAME.json``.

    Each file goes through a temporary file of its own and a rename
    (:func:`tactile_env.disk_cache.write_atomically`). The pair is read back
    and compared with the model's weights before this returns, so a file that would not load
    is never left behind silently.

    Args:
        model: A PPO or SAC model whose policy is the algorithm's ``MultiInputPolicy``.
        path: ``NAME.pt`` (or ``NAME.json``); the other file of the pair goes beside it.

    Returns:
        The path of ``NAME.pt``.

    Raises:
        TypeError: ``model`` is not of an algorithm of :data:`agents.sb3_classes.ALGOS`.
        ValueError: Its policy is of another class, or holds an argument a policy file cannot hold.
        RuntimeError: The files written do not read back as the model's policy.
    """
    path = _weights_path(path)
    algo = next((name for name, cls in ALGOS.items() if isinstance(model, cls)), None)
    if algo is None:
        raise TypeError(f"model must be one of {', '.join(c.__name__ for c in ALGOS.values())}, got {type(model)}")
    policy = model.policy
    if type(policy) is not POLICY_CLASSES[algo]:
        raise ValueError(f"{algo} policies are written as {POLICY_CLASSES[algo].__name__}, got {type(policy).__name__}")
    arguments = {**model.policy_kwargs, **policy._get_constructor_parameters()}
    weights = {name: tensor.detach().cpu().clone() for name, tensor in policy.state_dict().items()}
    buffer = io.BytesIO()
    th.save(weights, buffer)
    payload = buffer.getvalue()
    write_atomically(path, lambda stream: stream.write(payload))
    spec = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "algo": algo,
        "observation_space": _space_to_json(policy.observation_space),
        "action_space": _space_to_json(policy.action_space),
        "policy_kwargs": {
            name: _argument_to_json(name, value) for name, value in arguments.items() if name in policy_arguments(algo)
        },
        "max_contacts": max_contacts(policy.observation_space),
        "num_timesteps": int(model.num_timesteps),
        "versions": {
            "tactile_env": str(tactile_env.__version__),
            "stable_baselines3": str(stable_baselines3.__version__),
            "torch": str(th.__version__),
        },
        "weights_sha256": hashlib.sha256(payload).hexdigest(),
    }
    text = json.dumps(spec, indent=2, allow_nan=False) + "\n"
    write_atomically(config_path(path), lambda stream: stream.write(text.encode()))
    reread = load_policy(path).policy.state_dict()
    if reread.keys() != weights.keys() or not all(th.equal(reread[k], weights[k]) for k in weights):
        raise RuntimeError(f"{path} does not read back as the model's policy")
    return path


def _space_to_json(space: gym.Space) -> dict[str, Any]:
    if isinstance(space, gym.spaces.Dict):
        return {"type": "Dict", "spaces": {key: _space_to_json(sub) for key, sub in space.spaces.items()}}
    if not isinstance(space, gym.spaces.Box) or space.dtype.name not in _DTYPES:
        raise ValueError(f"only Dict and Box spaces of {', '.join(_DTYPES)} can be written, got {space}")
    return {
        "type": "Box",
        "shape": list(space.shape),
        "dtype": space.dtype.name,
        "low": _bound_to_json(space.low),
        "high": _bound_to_json(space.high),
    }


def _bound_to_json(bound: np.ndarray) -> float | list[float]:
    # A uniform bound is written once; its broadcast is the same Box.
    flat = bound.ravel()
    return float(flat[0]) if np.all(flat == flat[0]) else [float(v) for v in flat]


def _argument_to_json(name: str, value: Any) -> Any:
    if name in _CLASS_ARGUMENTS:
        names = {cls: key for key, cls in _CLASS_ARGUMENTS[name].items()}
        if value not in names:
            raise ValueError(
                f"{name}={value!r} has no name in a policy file; allowed: {', '.join(_CLASS_ARGUMENTS[name])}"
            )
        return names[value]
    return _plain_data(name, value)


def _plain_data(name: str, value: Any) -> Any:
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float) and math.isfinite(value):
        return value
    if isinstance(value, list | tuple):
        return [_plain_data(name, v) for v in value]
    if isinstance(value, Mapping) and all(isinstance(k, str) for k in value):
        return {k: _plain_data(name, v) for k, v in value.items()}
    raise ValueError(f"policy argument {name} holds {value!r}, which a policy file cannot hold as data")


def max_contacts(space: gym.Space) -> int | None:
    """The ``max_contacts`` a policy's observation space was built for.

    Args:
        space: The policy's observation space.

    Returns:
        The length of its ``contact_mask``; None if it has none (not a TactileExplore-v0 space).
    """
    mask = space.spaces.get("contact_mask") if isinstance(space, gym.spaces.Dict) else None
    if mask is None or mask.shape is None:
        return None
    return int(mask.shape[0])


# -- reading ------------------------------------------------------------------------------


def load_policy(path: str | Path) -> LoadedPolicy:
    """The policy of ``NAME.pt`` and ``NAME.json``; no code of the files runs.

    Args:
        path: ``NAME.pt`` or ``NAME.json``.

    Returns:
        The policy, its algorithm and the JSON description.

    Raises:
        FileNotFoundError: A file of the pair is missing.
        ValueError: The JSON or the weights are damaged, inconsistent or name anything outside
            the allowlists; the message names the file.
    """
    weights_file = _weights_path(path)
    spec_file = config_path(weights_file)
    for required in (spec_file, weights_file):
        if not required.is_file():
            raise FileNotFoundError(f"no policy file {required} (a policy is NAME.pt beside NAME.json)")
    try:
        spec = json.loads(spec_file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{spec_file} is not a JSON policy description: {error}") from None
    algo, observation_space, action_space, kwargs = _read_spec(spec, spec_file)
    payload = weights_file.read_bytes()
    if hashlib.sha256(payload).hexdigest() != spec["weights_sha256"]:
        raise ValueError(f"{weights_file} does not match the SHA-256 in {spec_file}: damaged, or from another export")
    try:
        weights = th.load(weights_file, map_location="cpu", weights_only=True)
    except Exception as error:  # weights_only refuses pickled objects; a damaged file fails in many ways
        raise ValueError(f"{weights_file} is not a weights-only tensor file: {type(error).__name__}: {error}") from None
    # The JSON's architecture is first built on the meta device (no memory), so that one asking
    # for billions of weights is refused by the comparison instead of allocated. SAC's policy
    # cannot be built there (it moves its parts to the CPU as it builds them): only after.
    try:
        blueprint = _build(algo, observation_space, action_space, kwargs, spec_file, "meta")
    except ValueError:
        blueprint = None
    if blueprint is not None:
        _check_weights(weights, blueprint.state_dict(), weights_file)
    policy = _build(algo, observation_space, action_space, kwargs, spec_file, "cpu")
    _check_weights(weights, policy.state_dict(), weights_file)
    policy.load_state_dict(weights, strict=True)
    policy.set_training_mode(False)
    return LoadedPolicy(policy=policy, algo=algo, spec=spec)


def _build(
    algo: str,
    observation_space: gym.spaces.Dict,
    action_space: gym.spaces.Box,
    kwargs: Mapping[str, Any],
    where: Path,
    device: str,
) -> BasePolicy:
    # Building a policy draws its initial weights from torch's generator: keep the caller's stream.
    with th.random.fork_rng(devices=[]), th.device(device):
        try:
            return POLICY_CLASSES[algo](observation_space, action_space, _no_learning, **kwargs)
        except (TypeError, ValueError, RuntimeError) as error:
            raise ValueError(f"{where}: cannot build the {algo} policy: {error}") from None


def _no_learning(progress_remaining: float) -> float:
    """The learning-rate schedule of a policy that is not trained."""
    return 0.0


def _weights_path(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix not in (".pt", ".json"):
        raise ValueError(f"a policy file is NAME.pt (with NAME.json beside it), got {path}")
    return path.with_suffix(".pt")


def _read_spec(spec: Any, where: Path) -> tuple[str, gym.spaces.Dict, gym.spaces.Box, dict[str, Any]]:
    def fail(message: str) -> ValueError:
        return ValueError(f"{where}: {message}")

    if not isinstance(spec, dict):
        raise fail("expected a JSON object")
    if spec.get("format") != FORMAT or spec.get("format_version") != FORMAT_VERSION:
        found = f"{spec.get('format')!r} version {spec.get('format_version')!r}"
        raise fail(f"expected format {FORMAT!r} version {FORMAT_VERSION}, got {found}")
    algo = spec.get("algo")
    if algo not in POLICY_CLASSES:
        raise fail(f"algo must be one of {', '.join(POLICY_CLASSES)}, got {algo!r}")
    if not isinstance(spec.get("weights_sha256"), str):
        raise fail("weights_sha256 must be the hex SHA-256 of the .pt file")
    observation_space = _space_from_json(spec.get("observation_space"), "observation_space", fail)
    action_space = _space_from_json(spec.get("action_space"), "action_space", fail)
    if not isinstance(observation_space, gym.spaces.Dict) or not isinstance(action_space, gym.spaces.Box):
        raise fail("observation_space must be a Dict space and action_space a Box")
    recorded = spec.get("max_contacts")
    if recorded != max_contacts(observation_space):
        raise fail(f"max_contacts {recorded!r} disagrees with the observation space")
    kwargs = spec.get("policy_kwargs")
    if not isinstance(kwargs, dict):
        raise fail("policy_kwargs must be an object")
    allowed = policy_arguments(algo)
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise fail(f"unknown policy argument(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}")
    kwargs = dict(kwargs)
    for name, classes in _CLASS_ARGUMENTS.items():
        if name in kwargs:
            if kwargs[name] not in classes:
                raise fail(f"{name} must be one of {', '.join(classes)}, got {kwargs[name]!r}")
            kwargs[name] = classes[kwargs[name]]
    return algo, observation_space, action_space, kwargs


def _space_from_json(data: Any, name: str, fail: Callable[[str], ValueError]) -> gym.Space:
    if not isinstance(data, dict):
        raise fail(f"{name} must be an object")
    if data.get("type") == "Dict":
        spaces = data.get("spaces")
        if not isinstance(spaces, dict) or not spaces:
            raise fail(f"{name}.spaces must be a non-empty object")
        return gym.spaces.Dict({key: _space_from_json(sub, f"{name}.{key}", fail) for key, sub in spaces.items()})
    if data.get("type") != "Box":
        raise fail(f"{name}.type must be Box or Dict, got {data.get('type')!r}")
    shape, dtype = data.get("shape"), data.get("dtype")
    if not isinstance(shape, list) or not shape or not all(type(n) is int and 0 < n <= 1_000_000 for n in shape):
        raise fail(f"{name}.shape must be a list of positive integers, got {shape!r}")
    if dtype not in _DTYPES:
        raise fail(f"{name}.dtype must be one of {', '.join(_DTYPES)}, got {dtype!r}")
    size = math.prod(shape)
    if size > 10_000_000:
        raise fail(f"{name}.shape {shape} is too large")
    bounds = []
    for key in ("low", "high"):
        value = data.get(key)
        values = value if isinstance(value, list) else [value]
        # exactly int or float, JSON's numbers (a bool is neither)
        numbers = all((type(v) is int or type(v) is float) and not math.isnan(v) for v in values)
        if not numbers or len(values) not in (1, size):
            raise fail(f"{name}.{key} must be a number or {size} numbers (no NaN), got {str(value)[:80]}")
        bounds.append(np.broadcast_to(np.array(values, dtype=np.float64), size).reshape(shape))
    low, high = bounds
    if np.any(low > high):
        raise fail(f"{name}: low exceeds high")
    return gym.spaces.Box(low=low.astype(dtype), high=high.astype(dtype), shape=tuple(shape), dtype=np.dtype(dtype))


def _check_weights(weights: Any, expected: Mapping[str, th.Tensor], where: Path) -> None:
    if not isinstance(weights, Mapping) or not all(isinstance(k, str) for k in weights):
        raise ValueError(f"{where} must hold a mapping of tensor names to tensors")
    missing, extra = sorted(set(expected) - set(weights)), sorted(set(weights) - set(expected))
    if missing or extra:
        raise ValueError(f"{where} does not fit its policy: missing {missing[:5]}, unexpected {extra[:5]}")
    for name, reference in expected.items():
        tensor = weights[name]
        if not isinstance(tensor, th.Tensor) or tensor.shape != reference.shape or tensor.dtype != reference.dtype:
            raise ValueError(
                f"{where}: {name} must be a {reference.dtype} tensor of shape {tuple(reference.shape)}, "
                f"got {getattr(tensor, 'dtype', type(tensor).__name__)} {tuple(getattr(tensor, 'shape', ()))}"
            )
        if tensor.is_floating_point() and not bool(th.isfinite(tensor).all()):
            raise ValueError(f"{where}: {name} holds non-finite values")


# -- stable-baselines3 zips (trusted files only) -------------------------------------------


def run_algo(path: str | Path) -> str | None:
    """The ``algo`` of the run config that belongs to the SB3 zip at ``path``, if there is one.

    Args:
        path: The zip; its run config is the first of
            :func:`agents.policy_paths.run_config_files` that names an algorithm of
            :data:`agents.sb3_classes.ALGOS`.

    Returns:
        "ppo", "sac", or None without such a config.
    """
    for candidate in run_config_files(path):
        if candidate.is_file():
            with candidate.open() as stream:
                config = yaml.safe_load(stream)
            if isinstance(config, dict) and config.get("algo") in ALGOS:
                return str(config["algo"])
    return None


def load_sb3_model(path: str | Path) -> tuple[BaseAlgorithm, str]:
    """The SB3 model of a ``.zip`` and its algorithm (from its run config, else PPO then SAC is tried).

    Loading an SB3 zip unpickles Python objects, which can run any code: load only files you
    trust, and convert them once with ``python -m train.export``.

    Args:
        path: The zip.

    Returns:
        The model, on the CPU, and its algorithm's name.

    Raises:
        FileNotFoundError: There is no file at ``path``.
        ValueError: No algorithm tried loads it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model at {path}; train one with `python -m train` (see train/README.md)")
    known = run_algo(path)
    order = [known] if known is not None else list(ALGOS)
    errors = []
    for algo in order:
        try:
            return ALGOS[algo].load(path, device="cpu"), algo
        except Exception as error:  # an SB3 zip of another algorithm fails in many ways
            errors.append(f"{algo}: {error}")
    raise ValueError(f"{path} is not a model of {' or '.join(order)}: " + "; ".join(errors))
