"""Exploration agents for TactileExplore-v0 behind one interface (:class:`agents.base.Agent`).

``make(name, env_or_workspace, **params)`` builds one by name, and :class:`AgentSpec` parses
the ``name:ARG`` specs of the command line (both in :mod:`agents.registry`); every agent's
``predict`` has the signature of a Stable-Baselines3 model. No agent imports the simulator.
"""

from agents.base import Agent, resolve_workspace
from agents.registry import AGENT_NAMES, AGENTS, AgentSpec, agent_class, make, parse_agent_specs

__all__ = [
    "AGENTS",
    "AGENT_NAMES",
    "Agent",
    "AgentSpec",
    "agent_class",
    "make",
    "parse_agent_specs",
    "resolve_workspace",
]
