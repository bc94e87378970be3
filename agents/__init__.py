"""Exploration agents for TactileExplore-v0 behind one interface (:class:`agents.base.Agent`).

``make(name, env_or_workspace, **params)`` builds one by name; every agent's ``predict`` has
the signature of a Stable-Baselines3 model. No agent imports the simulator.
"""

from __future__ import annotations

from typing import Any

from agents.base import Agent, EnvLike, resolve_workspace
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


def make(name: str, env_or_workspace: Workspace | EnvLike, *, preset: str | None = None, **params: Any) -> Agent:
    """The agent ``name`` for a Workspace or an env (anything with ``.unwrapped.workspace``).

    ``preset`` names one of the agent class's ``presets``; explicit ``params`` override it.
    An unknown name raises ValueError, an unknown parameter TypeError; both list what is allowed.
    """
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; agents: {', '.join(AGENTS)}")
    cls = AGENTS[name]
    unknown = sorted(set(params) - set(cls.param_names()))
    if unknown:
        raise TypeError(
            f"unknown parameter(s) {', '.join(unknown)} for agent {name!r}; allowed: {', '.join(cls.param_names())}"
        )
    if preset is None:
        return cls(env_or_workspace, **params)
    return cls.from_preset(preset, env_or_workspace, **params)


__all__ = ["AGENTS", "AGENT_NAMES", "Agent", "make", "resolve_workspace"]
