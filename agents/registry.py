"""The agents by name, and the one grammar of agent specs: ``name`` or ``name:ARG``.

ARG is a model path for ``learned`` (none: the shipped explorer) and a preset name for the
fixed agents (``gpc:authors_code``). Every entry point (benchmark, run, bench scripts) parses
specs here, so that they cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from agents.base import Agent, EnvLike
from agents.baselines import GridAgent, RandomAgent
from agents.gpc import GPCAgent
from agents.gpr import GPRAgent
from agents.learned import LearnedAgent
from agents.oracle import OracleAgent
from tactile_env.workspace import Workspace

#: The agents by name.
AGENTS: dict[str, type[Agent]] = {
    "random": RandomAgent,
    "grid": GridAgent,
    "gpr": GPRAgent,
    "gpc": GPCAgent,
    "oracle": OracleAgent,
    "learned": LearnedAgent,
}
AGENT_NAMES: tuple[str, ...] = tuple(AGENTS)
#: The agent whose ARG is a model path rather than a preset.
PATH_AGENT = "learned"


def make(name: str, env_or_workspace: Workspace | EnvLike, *, preset: str | None = None, **params: Any) -> Agent:
    """The agent ``name`` for a workspace or an env.

    Args:
        name: a key of :data:`AGENTS`.
        env_or_workspace: a :class:`Workspace`, or an env (anything with ``.unwrapped.workspace``).
        preset: one of the agent class's ``presets``; None for the defaults.
        **params: parameters of the agent's ``__init__``; they override the preset's.

    Returns:
        The agent.

    Raises:
        ValueError: an unknown name or preset (the message lists the allowed ones), or a bad value.
        TypeError: an unknown parameter (the message lists the allowed ones).
    """
    cls = agent_class(name)
    unknown = sorted(set(params) - set(cls.param_names()))
    if unknown:
        raise TypeError(
            f"unknown parameter(s) {', '.join(unknown)} for agent {name!r}; allowed: {', '.join(cls.param_names())}"
        )
    if preset is None:
        return cls(env_or_workspace, **params)
    return cls.from_preset(preset, env_or_workspace, **params)


def agent_class(name: str) -> type[Agent]:
    """The class of agent ``name``; an unknown name raises ValueError listing the agents."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; agents: {', '.join(AGENTS)}")
    return AGENTS[name]


@dataclass(frozen=True)
class AgentSpec:
    """A parsed agent spec: the agent's ``name`` and its ``argument`` (a path or a preset, or None)."""

    name: str
    argument: str | None = None

    @classmethod
    def parse(cls, text: str) -> AgentSpec:
        """``name`` or ``name:ARG``, stripped; the name must be registered and a preset known.

        A model path is not opened here (the learned agent checks its file when built).
        """
        if not isinstance(text, str):
            raise TypeError(f"an agent spec must be a string, got {text!r}")
        name, colon, argument = text.strip().partition(":")
        agent_class(name)
        if colon and not argument.strip():
            what = "a model path" if name == PATH_AGENT else "a preset"
            raise ValueError(f"agent spec {text!r}: expected {name}:ARG with ARG {what}, or {name} alone")
        spec = cls(name, argument.strip() if colon else None)
        if name != PATH_AGENT:
            spec.params()  # an unknown preset fails here, naming the allowed ones
        return spec

    def __str__(self) -> str:
        return self.name if self.argument is None else f"{self.name}:{self.argument}"

    def params(self) -> dict[str, Any]:
        """The parameters of the agent this spec builds (defaults, then the preset), without building it.

        For ``learned`` the model path is the only one given; the file is hashed, not described.
        """
        if self.name == PATH_AGENT:
            return {} if self.argument is None else {"path": self.argument}
        return agent_class(self.name).preset_params(self.argument)

    def description(self) -> str:
        """``Class(param=value, ...)`` of the fixed agent this spec builds; empty for ``learned``."""
        if self.name == PATH_AGENT:
            return ""
        params = ", ".join(f"{key}={value!r}" for key, value in self.params().items())
        return f"{agent_class(self.name).__name__}({params})"

    def make(self, env_or_workspace: Workspace | EnvLike, seed: int | None = None) -> Agent:
        """The agent this spec names.

        Args:
            env_or_workspace: a :class:`Workspace`, or an env (anything with ``.unwrapped.workspace``).
            seed: the agent's seed.

        Returns:
            The agent.
        """
        if self.name == PATH_AGENT:
            return make(self.name, env_or_workspace, seed=seed, **self.params())
        return make(self.name, env_or_workspace, seed=seed, preset=self.argument)


def parse_agent_specs(text: str | Sequence[str]) -> list[AgentSpec]:
    """A comma-separated string (or a sequence) of agent specs, each parsed by :meth:`AgentSpec.parse`.

    Raises ValueError for an empty list or entry, an unknown agent or preset.
    """
    entries = text.split(",") if isinstance(text, str) else list(text)
    if not entries or any(not str(entry).strip() for entry in entries):
        raise ValueError(f"an agent list names one or more of {', '.join(AGENT_NAMES)}, comma-separated; got {text!r}")
    return [AgentSpec.parse(entry) for entry in entries]
