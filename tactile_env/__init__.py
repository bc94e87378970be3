"""TactileExplore: a Gymnasium benchmark for active tactile exploration (Jamali et al. 2016).

``import tactile_env`` registers the environment ids in :data:`ENV_IDS`; the simulator is
imported only when an environment is made.
"""

from __future__ import annotations

import gymnasium as gym

from tactile_env.workspace import Workspace

__version__ = "0.1.0"
#: Each registered id and its entry point: the continuous waypoint env, and the same env with one
#: discrete action per cell (``tactile_env.discrete_waypoints``, TactileExplore-v0's arguments plus ``n_cells``).
ENTRY_POINTS: dict[str, str] = {
    "TactileExplore-v0": "tactile_env.env:TactileExploreEnv",
    "TactileExploreDiscrete-v0": "tactile_env.discrete_waypoints:TactileExploreDiscreteEnv",
}
ENV_IDS: tuple[str, ...] = tuple(ENTRY_POINTS)


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium; calling it again does nothing."""
    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register_envs()

__all__ = ["ENV_IDS", "Workspace", "__version__", "register_envs"]
