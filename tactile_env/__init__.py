"""TactileExplore: a Gymnasium benchmark for active tactile exploration (Jamali et al. 2016).

``import tactile_env`` registers the environment ids in :data:`ENV_IDS`; the simulator is
imported only when an environment is made.
"""

from __future__ import annotations

import gymnasium as gym

from tactile_env.workspace import Workspace

__version__ = "0.1.0"
ENV_IDS: tuple[str, ...] = ("TactileExplore-v0",)


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium; calling it again does nothing."""
    if "TactileExplore-v0" not in gym.registry:
        gym.register(id="TactileExplore-v0", entry_point="tactile_env.env:TactileExploreEnv")


register_envs()

__all__ = ["ENV_IDS", "Workspace", "__version__", "register_envs"]
