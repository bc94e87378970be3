"""The interface every exploration agent follows, fixed or learned.

An agent maps an observation of TactileExplore-v0 (see :mod:`tactile_env.observation`) to the
next waypoint, an action in [-1, 1]^2. :meth:`Agent.predict` has the signature of a
Stable-Baselines3 model, so agents and trained SB3 models are interchangeable in
``stable_baselines3.common.evaluation.evaluate_policy``.
"""

from __future__ import annotations

import abc
import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol

import numpy as np

from tactile_env.observation import decode_contacts
from tactile_env.validation import check_integer
from tactile_env.workspace import Workspace


class EnvLike(Protocol):
    """Anything with ``.unwrapped.workspace``: a TactileExplore env, wrapped or not."""

    @property
    def unwrapped(self) -> Any: ...


def resolve_workspace(env_or_workspace: Workspace | EnvLike) -> Workspace:
    """The workspace an agent works in.

    Args:
        env_or_workspace: a :class:`Workspace`, or a Gymnasium env (anything with ``.unwrapped.workspace``).

    Returns:
        The workspace itself, or the env's.

    Raises:
        TypeError: ``env_or_workspace`` is neither.
    """
    if isinstance(env_or_workspace, Workspace):
        return env_or_workspace
    workspace = getattr(getattr(env_or_workspace, "unwrapped", None), "workspace", None)
    if isinstance(workspace, Workspace):
        return workspace
    raise TypeError(
        "agents need a tactile_env.workspace.Workspace or an env whose .unwrapped.workspace is one, "
        f"got {type(env_or_workspace).__name__}"
    )


@dataclass(frozen=True)
class ScoreMapInfo:
    """How a figure names an agent's score map (``last_maps_[score_map]``), in plain words.

    Attributes:
        label: what the map is, short (``"GP variance"``); a frame titles the map ``"<label>: next = <next_at>"``.
        next_at: where on the map the next waypoint is: ``"max"`` or ``"min"``.
        unit: the unit the map is shown in (``"mm²"``); ``""`` for a dimensionless map.
        to_unit: the factor from the map's values to ``unit`` (1e6 for a map in m² shown in mm²).
    """

    label: str
    next_at: Literal["max", "min"]
    unit: str = ""
    to_unit: float = 1.0


class Agent(abc.ABC):
    """An exploration policy: contacts so far -> next waypoint.

    scikit-learn manners: ``__init__`` only stores (and checks) parameters; what a decision
    computes is kept in attributes ending in an underscore. Each environment slot of a batched
    observation has its own random generator, seeded from ``seed`` and the slot index, so the
    same seed gives the same actions and :meth:`reset` replays them.

    Args:
        workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one.
        seed: seed of the agent's generators; ``None`` draws fresh entropy at every reset.

    Raises:
        ValueError: ``seed`` is not None or an integer >= 0.

    Attributes:
        last_maps_: the maps behind the last decision, each (N, N) on the query grid, index
            [i, j] = (x_i, y_j) as in the observation's ``maps``; empty where none is meaningful.
            In a batched call, those of the last environment. ``last_scores_`` is the one optimised.
        rngs_: the random generator of each environment slot, by slot index (emptied by :meth:`reset`).
    """

    #: Named parameter sets for :meth:`from_preset`; values override the defaults of ``__init__``.
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    #: The entry of ``last_maps_`` that the decision optimises, or ``None``.
    score_map: ClassVar[str | None] = None
    #: That map in plain words, and whether the next waypoint is its max or min; ``None``: not described.
    score_map_info: ClassVar[ScoreMapInfo | None] = None

    def __init__(self, workspace: Workspace | EnvLike, *, seed: int | None = None) -> None:
        self.workspace = resolve_workspace(workspace)
        if seed is not None:
            check_integer("seed", seed, minimum=0)
        self.seed = seed

    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        """The keyword parameters of ``__init__`` (``seed`` included)."""
        parameters = inspect.signature(cls.__init__).parameters.values()
        return tuple(p.name for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY)

    @classmethod
    def from_preset(cls, preset: str, workspace: Workspace | EnvLike, **params: Any) -> Agent:
        """An agent with the parameters of ``presets[preset]``, overridden by ``params``.

        Args:
            preset: a key of :attr:`presets`.
            workspace: the workspace, or an env whose ``.unwrapped.workspace`` is one.
            **params: parameters of ``__init__`` that override the preset's.

        Returns:
            The agent.

        Raises:
            ValueError: ``preset`` is not one of :attr:`presets`, or a parameter is out of range.
        """
        cls.preset_params(preset)  # an unknown preset fails here, naming the allowed ones
        return cls(workspace, **{**cls.presets[preset], **params})

    @classmethod
    def preset_params(cls, preset: str | None = None) -> dict[str, Any]:
        """The parameters an agent built with ``preset`` (or none) would have, without building it.

        Agents that need an env to be built (the oracle) can be described this way.

        Args:
            preset: a key of :attr:`presets`; None for the defaults.

        Returns:
            The defaults of ``__init__``, overridden by ``presets[preset]``, by parameter name.

        Raises:
            ValueError: ``preset`` is not one of :attr:`presets`.
        """
        signature = inspect.signature(cls.__init__).parameters
        params = {name: signature[name].default for name in cls.param_names()}
        if preset is not None:
            if preset not in cls.presets:
                allowed = ", ".join(map(repr, cls.presets)) or "none"
                raise ValueError(f"unknown preset {preset!r} for {cls.__name__}; presets: {allowed}")
            params.update(cls.presets[preset])
        return params

    def get_params(self) -> dict[str, Any]:
        """The agent's parameters by name, as ``__init__`` stored them (scikit-learn's ``get_params``)."""
        return {name: getattr(self, name) for name in self.param_names()}

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"

    @property
    def last_scores_(self) -> np.ndarray | None:
        """The map the last decision optimised, (N, N) on the query grid (``last_maps_[score_map]``), or ``None``."""
        return getattr(self, "last_maps_", {}).get(self.score_map)

    def reset(self) -> None:
        """Start a new episode in every environment slot: generators re-seeded from ``seed``."""
        self.rngs_: dict[int, np.random.Generator] = {}
        self.last_maps_: dict[str, np.ndarray] = {}

    def predict(
        self,
        obs: Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The next action for one observation (shape (2,)) or a batch of them ((n_envs, 2)).

        A batch is told by ``obs["contact_mask"]`` of shape (n_envs, max_contacts) instead of
        (max_contacts,); that key's shape does not depend on how ``contacts`` is laid out. The
        arguments are those of SB3's ``BasePolicy.predict``.

        Args:
            obs: the env's Dict observation, or a batch of them (a leading axis on every entry).
            state: ignored (agents keep no recurrent state).
            episode_start: ``episode_start[i]`` true starts a new episode in slot i; None for none.
            deterministic: ignored, since an agent's randomness (the random agent's, the first
                random contacts) is its policy.

        Returns:
            The action(s), float32 in [-1, 1], and None for the state.
        """
        if not hasattr(self, "rngs_"):
            self.reset()
        starts = np.zeros(0, dtype=bool) if episode_start is None else np.atleast_1d(episode_start).astype(bool)
        if np.ndim(obs["contact_mask"]) == 1:
            if starts.any():
                self.rngs_.pop(0, None)
            return self._act(obs, slot=0), None
        n_envs = len(obs["contact_mask"])
        actions = np.empty((n_envs, 2), dtype=np.float32)
        for i in range(n_envs):
            if i < len(starts) and starts[i]:
                self.rngs_.pop(i, None)
            actions[i] = self._act({key: value[i] for key, value in obs.items()}, slot=i)
        return actions, None

    def _act(self, obs: Mapping[str, np.ndarray], slot: int) -> np.ndarray:
        if slot not in self.rngs_:
            self.rngs_[slot] = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(slot,)))
        xy_m = self._next_xy_m(decode_contacts(obs, self.workspace), self.rngs_[slot])
        return np.clip(self.workspace.xy_m_to_action(xy_m), -1.0, 1.0).astype(np.float32)

    def _uniform_xy_m(self, rng: np.random.Generator) -> np.ndarray:
        """A waypoint drawn uniformly over the workspace rectangle [m], shape (2,)."""
        return rng.uniform(self.workspace.low_xy_m, self.workspace.high_xy_m)

    @abc.abstractmethod
    def _next_xy_m(self, contacts_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The next waypoint (x, y) [m], shape (2,), from the contacts so far (n_contacts, 3) [m]."""
