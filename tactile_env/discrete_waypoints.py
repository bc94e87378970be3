"""Discrete waypoints for RL: one action per cell of a :class:`~tactile_env.cells.CellGrid`, with action masks.

:class:`DiscreteWaypoints` wraps a TactileExplore env (``gym.make("TactileExplore-v0", ...)``,
wrapped or not); :class:`TactileExploreDiscreteEnv` is the same as one env, registered as
``TactileExploreDiscrete-v0`` with TactileExplore-v0's arguments plus ``n_cells``::

    env = gym.make("TactileExploreDiscrete-v0", object="arch", max_contacts=150, n_cells=40)
    model = sb3_contrib.MaskablePPO("MultiInputPolicy", env)

Decisions, and why:

- **Actions.** ``Discrete(n_cells ** 2)``: action k is cell (a, b) = ``divmod(k, n_cells)``, the
  x-major order of the query grid; the waypoint is the cell's centre (``CellGrid.centres_action``,
  the env's ``xy_m_to_action`` of the centre), so a cell's tap always starts inside the cell.
- **Masks** (:meth:`DiscreteWaypoints.action_masks`, what sb3-contrib's ``MaskablePPO`` reads):
  a cell is masked once it was chosen in this episode, or once it holds a contact (channel 1 of the
  observation, the cells of ``maps[1]``). Chosen cells, because every step ends in a contact and a
  second tap at the same waypoint lands on the same spot (exactly so without noise), so it
  cannot improve the reconstruction; cells holding a contact too, because a contact beside a wall
  lands in a neighbouring cell (the pad meets the edge several mm from the waypoint), whose
  surface the reconstruction already knows there. It is also the rule of the learned explorer
  that these channels come from (the best cell neither sampled nor chosen), so a policy distilled
  from it and fine-tuned with ``MaskablePPO`` chooses among the same cells. Masks never exclude
  every cell: once every cell is masked (more contacts than cells), every cell is allowed again.
- **Masked actions are allowed**, not errors: Gymnasium says every action of the action space is
  valid, and the env checkers, random agents and ``action_space.sample()`` ignore masks.
  The step taps the cell as any other and says so in ``info["masked_action"]``;
  ``MaskablePPO`` never picks one, and ``env.action_space.sample(mask=env.action_masks().astype(np.int8))``
  samples only allowed cells. Actions outside the space (out of range, not an integer) raise
  ``ValueError``.
- **Observation.** The wrapped env's Dict plus ``cells``: the six channels of
  :func:`tactile_env.cells.cell_channels`, float32, flattened to (6 * n_cells ** 2,) (entry
  c * n_cells ** 2 + a * n_cells + b is channel c of cell [a, b]; ``reshape(6, n_cells,
  n_cells)`` restores the planes), bounds per channel (:func:`tactile_env.cells.cell_channels_space`).
  Float32, because the channels must be the learned explorer's to the bit, which uint8 images would
  round (distance and coordinates). Flat, because stable-baselines3 takes a 3-D Box for an image
  and warns unless it is uint8 in [0, 255], and its ``MultiInputPolicy`` flattens a float Box
  anyway; the uint8 ``maps`` stay in the Dict for its CNN. ``MultiInputPolicy`` works as is.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from tactile_env.cells import CellGrid, cell_channels, cell_channels_space
from tactile_env.env import TactileExploreEnv
from tactile_env.validation import check_integer
from tactile_env.workspace import Workspace

#: The observation key of the cell channels.
CELLS_KEY = "cells"

Observation = dict[str, np.ndarray]


class DiscreteWaypoints(gym.Wrapper[Observation, np.int64, Observation, np.ndarray]):
    """TactileExplore with one discrete action per cell of a :class:`CellGrid` (module docstring).

    Args:
        env: a TactileExplore env (wrapped or not): its ``unwrapped.workspace`` is a
            :class:`Workspace`, its observation a Dict with ``maps`` and ``budget_left``.
        n_cells: cells per side; it must divide the workspace's ``query_grid_n`` (80: 2, 4, 5, 8,
            10, 16, 20, 40 or 80). With 40, a cell is 2 x 2 query points, 3.3 mm x 2.5 mm.

    Attributes:
        grid: the cell grid.
        n_cells: cells per side.

    Info: the wrapped env's, plus ``cell``, the (a, b) of the step's action, and ``masked_action``,
    whether :meth:`action_masks` excluded it.

    Raises:
        TypeError: an env without a workspace or without the observation keys.
        ValueError: a bad ``n_cells``.
    """

    def __init__(self, env: gym.Env[Observation, np.ndarray], n_cells: int = 40) -> None:
        workspace = getattr(env.unwrapped, "workspace", None)
        if not isinstance(workspace, Workspace):
            raise TypeError(f"DiscreteWaypoints needs a TactileExplore env (with .unwrapped.workspace), got {env}")
        inner_space = env.observation_space
        if not isinstance(inner_space, spaces.Dict) or not {"maps", "budget_left"} <= set(inner_space.spaces):
            raise TypeError(f"DiscreteWaypoints needs a Dict observation with maps and budget_left, got {inner_space}")
        if CELLS_KEY in inner_space.spaces:
            raise TypeError(f"the observation already has a {CELLS_KEY!r} key: is the env wrapped twice?")
        grid = CellGrid(workspace, n_cells)
        super().__init__(env)
        self.grid: CellGrid = grid
        self.n_cells: int = grid.n_cells
        self.action_space = spaces.Discrete(grid.size)
        # gymnasium types a Dict space as a space of its sub-spaces, not of the observations it holds
        self.observation_space = cast(
            "spaces.Space[Observation]",
            spaces.Dict({**inner_space.spaces, CELLS_KEY: cell_channels_space(grid)}),
        )
        self._chosen: np.ndarray = np.zeros((grid.n_cells, grid.n_cells), dtype=bool)
        self._sampled: np.ndarray = np.zeros((grid.n_cells, grid.n_cells), dtype=bool)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Reset the wrapped env (``seed`` and ``options`` as it takes them); no cell is chosen yet.

        Returns:
            The observation (with ``cells``) and the wrapped env's info.
        """
        observation, info = self.env.reset(seed=seed, options=options)
        self._chosen[:] = False
        return self._observation(observation), info

    def step(self, action: int | np.integer[Any] | np.ndarray) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """Tap at the centre of cell ``action``.

        Args:
            action: the cell index k in [0, n_cells ** 2), cell (a, b) = ``divmod(k, n_cells)``: an
                int, a numpy integer or a 0-d integer array. A masked cell is tapped too
                (``info["masked_action"]``).

        Returns:
            The wrapped env's step, the observation with ``cells``, the info with ``cell`` and
            ``masked_action``.

        Raises:
            ValueError: an action that is not an integer in [0, n_cells ** 2).
            RuntimeError: from the wrapped env, before the first reset or after the last contact.
        """
        a, b = self.cell_of_action(action)
        masked = not self.action_masks()[a * self.n_cells + b]
        observation, reward, terminated, truncated, info = self.env.step(self.grid.centres_action[a, b].copy())
        self._chosen[a, b] = True
        info = {**info, "cell": (a, b), "masked_action": masked}
        return self._observation(observation), float(reward), terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """Which actions are allowed now: bool (n_cells ** 2,), False for the masked cells (module docstring).

        A cell is masked once it was chosen in this episode or holds a contact; once every cell is,
        none is (all True). Before the first reset every cell is allowed.
        """
        excluded = self._chosen | self._sampled
        if excluded.all():
            return np.ones(self.grid.size, dtype=bool)
        return ~excluded.ravel()

    def cell_of_action(self, action: int | np.integer[Any] | np.ndarray) -> tuple[int, int]:
        """The cell (a, b) = ``divmod(action, n_cells)`` of a valid action (see :meth:`step`); else ValueError."""
        if isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer):
            action = action.item()  # SB3's predict() on one observation returns a 0-d array
        index = check_integer(
            f"the action of DiscreteWaypoints (a cell index, cell (a, b) = divmod(k, {self.n_cells}))",
            action,
            0,
            self.grid.size - 1,
        )
        a, b = divmod(index, self.n_cells)
        return a, b

    def _observation(self, observation: Observation) -> Observation:
        cells = cell_channels(observation["maps"], observation["budget_left"], self.grid)
        self._sampled = cells[1] > 0
        return {**observation, CELLS_KEY: cells.ravel()}


class TactileExploreDiscreteEnv(gym.Env[Observation, np.int64], EzPickle):
    """TactileExplore-v0 behind :class:`DiscreteWaypoints`, as one env: ``TactileExploreDiscrete-v0``.

    A Gymnasium env that holds the wrapper, rather than the wrapper itself, so that
    ``gym.make("TactileExploreDiscrete-v0").unwrapped`` is the discrete env that the env checkers
    and ``get_wrapper_attr("action_masks")`` meet.

    ## Description
    As :class:`tactile_env.env.TactileExploreEnv`, with the waypoint chosen among the cells of a
    :class:`tactile_env.cells.CellGrid` (see :mod:`tactile_env.discrete_waypoints`).

    ## Action Space
    ``Discrete(n_cells ** 2)``: action k taps at the centre of cell (a, b) = ``divmod(k, n_cells)``,
    x-major. :meth:`action_masks` (for sb3-contrib's ``MaskablePPO``) masks the cells chosen in
    this episode or holding a contact; masked actions are allowed (``info["masked_action"]``).

    ## Observation Space
    TactileExplore-v0's Dict plus ``cells``, float32 (6 * n_cells ** 2,): the six cell channels of
    :func:`tactile_env.cells.cell_channels` flattened (reconstruction height, sampled, distance to
    the nearest contact, x, y, budget used).

    ## Rewards, Starting State, Episode End
    TactileExplore-v0's: the RMSE reduction of the step [mm]; no contacts; truncation after
    ``max_contacts``.

    ## Info
    TactileExplore-v0's, plus ``cell`` (a, b) and ``masked_action`` on every step.

    ## Arguments
    TactileExplore-v0's, as keywords, plus ``n_cells`` (default 40; a divisor >= 2 of the
    workspace's ``query_grid_n``). ``n_cells`` is checked before anything is built.

    ## Version History
    - v0: initial version.

    Attributes:
        waypoints: the :class:`DiscreteWaypoints` it steps.
        base_env: the :class:`TactileExploreEnv` it drives (its simulation and ground truth).
        grid, n_cells, workspace, max_contacts: as their names say.
    """

    metadata: dict[str, Any] = TactileExploreEnv.metadata

    def __init__(self, *, n_cells: int = 40, **env_kwargs: Any) -> None:
        # n_cells fails before a physics server is started; a bad workspace is left to the env's own check
        workspace = env_kwargs.get("workspace")
        CellGrid(workspace if isinstance(workspace, Workspace) else Workspace(), n_cells)
        EzPickle.__init__(self, n_cells=n_cells, **env_kwargs)
        self.base_env = TactileExploreEnv(**env_kwargs)
        self.waypoints = DiscreteWaypoints(self.base_env, n_cells)
        self.grid = self.waypoints.grid
        self.n_cells = self.waypoints.n_cells
        self.workspace = self.base_env.workspace
        self.max_contacts = self.base_env.max_contacts
        self.render_mode = self.base_env.render_mode
        self.action_space = cast("spaces.Space[np.int64]", self.waypoints.action_space)
        self.observation_space = self.waypoints.observation_space

    # One random generator: the simulated env's, which draws objects, poses and noise. Gymnasium's
    # seeding (np_random, np_random_seed) and its env checker read these two attributes.
    @property
    def _np_random(self) -> np.random.Generator | None:
        return self.base_env._np_random

    @_np_random.setter
    def _np_random(self, value: np.random.Generator | None) -> None:
        self.base_env._np_random = value

    @property
    def _np_random_seed(self) -> int | None:
        return self.base_env._np_random_seed

    @_np_random_seed.setter
    def _np_random_seed(self, value: int | None) -> None:
        self.base_env._np_random_seed = value

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Start an episode, as :meth:`TactileExploreEnv.reset` (``seed`` seeds its RNG; ``options``: ``object``).

        Returns:
            The first observation (with ``cells``) and the info dict.
        """
        return self.waypoints.reset(seed=seed, options=options)

    def step(self, action: int | np.integer[Any] | np.ndarray) -> tuple[Observation, float, bool, bool, dict[str, Any]]:
        """Tap at the centre of cell ``action`` (see :meth:`DiscreteWaypoints.step`).

        Returns:
            observation, reward [mm], terminated (always False), truncated, info.
        """
        return self.waypoints.step(action)

    def action_masks(self) -> np.ndarray:
        """The allowed actions, bool (n_cells ** 2,) (see :meth:`DiscreteWaypoints.action_masks`)."""
        return self.waypoints.action_masks()

    def render(self) -> np.ndarray | None:
        """The scene with the contacts drawn, as :meth:`TactileExploreEnv.render`."""
        return self.base_env.render()

    def close(self) -> None:
        """Disconnect the physics server; safe to call more than once."""
        base_env = getattr(self, "base_env", None)
        if base_env is not None:
            base_env.close()
        super().close()
