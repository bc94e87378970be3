"""TactileExploreEnv: a fingertip taps an object on a table; the contacts rebuild its surface."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from tactile_env.finger import TAXEL_MAX, Finger, FingerConfig, TapResult
from tactile_env.ground_truth import GroundTruth, check_scan_arguments, ground_truth
from tactile_env.object_source import ObjectSource
from tactile_env.objects import ObjectMesh
from tactile_env.observation import build_observation, observation_space
from tactile_env.sim import Simulation, display_problem
from tactile_env.surface_estimate import SurfaceEstimate
from tactile_env.validation import check_choice, check_integer, check_number
from tactile_env.vertical_tap import surface_heights_m
from tactile_env.workspace import Workspace

MAX_CONTACTS_LIMIT = 10_000  # the observation and the buffers grow with it (10**9 asked for 22 GB)
IMAGE_SIZE_PX_RANGE = (16, 4096)  # smallest and largest side of the rgb_array image [px]


class TactileExploreEnv(gym.Env[dict[str, np.ndarray], np.ndarray], EzPickle):
    """Active tactile exploration of an object's surface (Jamali et al. 2016).

    ## Description
    A simulated iCub fingertip with 12 taxels explores an object resting on a table inside a
    13 cm x 10 cm x 6 cm workspace (paper section IV). At every step the agent picks an
    (x, y) waypoint; the finger taps down there until a tactile contact with the object or
    the table (section IV-B, Fig. 6). The contacts build a point cloud from which the surface
    is reconstructed by natural-neighbour interpolation; the goal is to reduce, with as few
    contacts as possible, the RMSE between that surface and the benchmark surface scanned on
    a 2.5 mm grid (section V-A).

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the waypoint, mapped linearly onto the workspace rectangle
    (-1 -> 0 m, +1 -> size_x_m or size_y_m). Use :meth:`xy_m_to_action` and
    :meth:`action_to_xy_m` to convert. Actions outside [-1, 1] are clipped
    (``info["action_clipped"]``); NaN or inf raise a ValueError.

    ## Observation Space
    A Dict with fixed shapes (see :mod:`tactile_env.observation`): ``contacts``
    (3 * max_contacts,) in [-1, 1], the (max_contacts, 3) table flattened row by row,
    ``contact_mask`` (max_contacts,), ``maps`` uint8
    (2, 80, 80) holding the current reconstruction and where the finger has sampled, and
    ``budget_left`` (1,). It suits stable-baselines3's ``MultiInputPolicy``.

    ## Rewards
    The RMSE reduction of the step, ``rmse_before - rmse_after`` in millimetres, both
    evaluated on the 80 x 80 query grid (:class:`tactile_env.surface_estimate.SurfaceEstimate`).
    The episode's rewards sum to the start RMSE minus the final RMSE.

    ## Info
    ``reset`` and ``step`` return, with units in the key names:

    - ``rmse_mm``: the RMSE of the reconstruction against the benchmark surface [mm];
      ``start_rmse_mm``: the RMSE at the reset, the flat table's [mm];
    - ``total_robot_time_s``: robot time of the episode so far [s]; ``n_contacts``;
    - ``reset`` only: ``object``, the name of the episode's object (procedural and posed ones
      name their shape and pose);
    - ``step`` only: ``rmse_before_mm``, the RMSE before the step [mm]; ``contact_m``, the
      contact (x, y, z) [m] as ``contact_report`` says, noise included; ``waypoint_m``, the
      waypoint (x, y) [m] after clipping; ``action_clipped``; ``on_object``, whether the tap met
      the object (not the table); ``taps``, the finger's extensions for this contact;
      ``robot_time_s``, robot time of this contact [s]; ``total_taps``; ``taxels``, the 12 taxel
      values (0 to 250, noise included); ``force_n``, the force estimated from them [N].

    The keys of v0's first release, without units, stay for one more release with the same
    values: ``rmse`` (= ``rmse_mm``), ``start_rmse``, ``rmse_before``, ``total_robot_time``,
    ``robot_time``, ``contact``, ``waypoint``, ``force``.

    ## Starting State
    No contacts; the reconstruction is the flat table (z = 0), whose RMSE is the episode's
    starting RMSE. The hand starts above the workspace centre. With ``random_pose`` the
    object is rotated about z and shifted on every reset; with ``object="random"`` a new
    procedural shape is drawn on every reset, both from the env's RNG.

    ## Episode End
    Truncation after ``max_contacts`` contacts. There is no termination.

    ## Arguments
    - ``object``: a built-in name (``arch``, ``sawtooth``, ``wave``, ``ridge``, ``block``,
      ``rounded_block``), a mesh file (``.obj``, ``.stl``, ``.urdf``), ``random`` /
      ``random-test`` (a new procedural shape from the train / test family on every reset) or
      ``random:K`` / ``random-test:K`` (shape K of that family). Default ``arch``.
    - ``max_contacts``: contacts per episode, 1 to ``MAX_CONTACTS_LIMIT`` = 10,000 (default 150,
      the paper's).
    - ``render_mode``: None, ``"rgb_array"`` (TinyRenderer image, headless) or ``"human"`` (GUI;
      it needs a display, else a RuntimeError at construction says to use ``"rgb_array"``).
    - ``workspace``: a :class:`Workspace` (default: the paper's, 80 x 80 query grid).
    - ``finger``: a :class:`FingerConfig` (geometry, taxels, force threshold, speeds).
    - ``contact_report``: which point of a tap is the contact (:data:`tactile_env.finger.CONTACT_REPORTS`):
      ``"surface"`` (default), the point of the surface the pad touched; or ``"fingertip"``, the
      fingertip frame's position at detection, what a robot's forward kinematics report (the
      authors' code uses ``Finger::getPositionCorrected``); beside a wall the two lie several mm
      apart. The benchmark surface is scanned the same way, so it stays what the finger can
      measure. The default keeps the meaning of v0's contacts, with which every published table
      of v0 was made; ``"fingertip"`` is the harder, more realistic setting.
    - ``contact_noise_m``: std of Gaussian noise on each contact position [m] (default 0).
    - ``taxel_noise``: std of Gaussian noise on the taxel values, in taxel units (default 0).
    - ``random_pose``: random yaw and offset of the object on every reset (default False).
    - ``pose_offset_m``: largest offset along x and y for ``random_pose`` [m] (default 0.01).
    - ``fit_mesh``, ``mesh_scale``: for mesh files, fit into the workspace (a bool, default True)
      or scale (None or a finite number > 0).
    - ``ground_truth_spacing_m``: spacing of the benchmark scan [m] (default 0.0025).
    - ``scan_method``: how the benchmark scan is made (:data:`tactile_env.ground_truth.SCAN_METHODS`):
      ``"taps"`` (default), a tap of the simulated finger at every node, about 1 s per new object;
      or ``"height_field"``, the vertical tap computed from the mesh
      (:mod:`tactile_env.vertical_tap`), about 20 ms, for training on many new shapes. With
      ``"height_field"`` the finger's tap estimate is also computed from the mesh instead of
      pybullet's ray casts (about 0.3 s a new object), so that a reset to a new shape costs about
      40 ms in all (``benchmarks/bench_scan.py``). The taps then start their search from another
      estimate: of 1200 taps on four objects, 1188 gave the same contact to 1 µm, all but one
      within 0.05 mm. The benchmark surface
      differs from the default's where pybullet reports several contact points or misses one
      (measured in :mod:`tactile_env.vertical_tap`): published numbers use ``"taps"``.
    - ``image_size_px``: side of the ``rgb_array`` image, an integer in ``IMAGE_SIZE_PX_RANGE`` =
      16 to 4096 px (default 480).

    Every argument is checked before anything is built, with a TypeError or ValueError that
    says what is allowed.

    ``copy.deepcopy`` and pickle give a fresh env built from these constructor arguments, with
    its own physics server (Gymnasium's ``EzPickle``): the episode, the RNG state and an object
    chosen by ``reset(options=...)`` are not carried over, so reset the copy before using it.

    ## Version History
    - v0: initial version. Later additions keep v0's observations and rewards for the same
      arguments: ``contact_report`` (its default is v0's contacts), the argument checks, copies,
      and info keys with units (``rmse_mm``, ``start_rmse_mm``, ``rmse_before_mm``,
      ``robot_time_s``, ``total_robot_time_s``, ``contact_m``, ``waypoint_m``, ``force_n``); the
      unit-less keys they replace (``rmse``, ``start_rmse``, ``rmse_before``, ``robot_time``,
      ``total_robot_time``, ``contact``, ``waypoint``, ``force``) are kept for one release, then
      removed. ``scan_method`` (its default is v0's scan).
    """

    # gym.Env declares metadata an instance attribute, which a ClassVar would contradict
    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        object: str = "arch",
        max_contacts: int = 150,
        render_mode: str | None = None,
        *,
        workspace: Workspace | None = None,
        finger: FingerConfig | None = None,
        contact_report: str = "surface",
        contact_noise_m: float = 0.0,
        taxel_noise: float = 0.0,
        random_pose: bool = False,
        pose_offset_m: float = 0.01,
        fit_mesh: bool = True,
        mesh_scale: float | None = None,
        ground_truth_spacing_m: float = 0.0025,
        image_size_px: int = 480,
        scan_method: str = "taps",
    ) -> None:
        # Every check comes before anything is allocated or built (the observation space, pybullet).
        check_integer("max_contacts", max_contacts, 1, MAX_CONTACTS_LIMIT)
        check_choice("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        workspace, finger = check_scan_arguments(workspace, finger, contact_report, ground_truth_spacing_m, scan_method)
        check_number("contact_noise_m", contact_noise_m, 0.0, unit="m")
        check_number("taxel_noise", taxel_noise, 0.0, unit="taxel units")
        check_integer("image_size_px", image_size_px, *IMAGE_SIZE_PX_RANGE)
        if render_mode == "human" and (problem := display_problem()) is not None:
            # pybullet's GUI would call exit() in C++: the process would end, not raise.
            raise RuntimeError(
                f'render_mode="human" opens the pybullet GUI, which needs a display: {problem}. '
                'Use render_mode="rgb_array" for images without a display.'
            )
        # The object's own checks come last, then a fixed object is loaded (and its errors raised)
        # now, not at the first reset.
        self._objects = ObjectSource(
            object,
            workspace,
            fit_mesh=fit_mesh,
            mesh_scale=mesh_scale,
            random_pose=random_pose,
            pose_offset_m=pose_offset_m,
        )
        # deepcopy and pickle rebuild the env from these arguments, with a physics server of its own.
        EzPickle.__init__(
            self,
            object,
            max_contacts,
            render_mode,
            workspace=workspace,
            finger=finger,
            contact_report=contact_report,
            contact_noise_m=contact_noise_m,
            taxel_noise=taxel_noise,
            random_pose=random_pose,
            pose_offset_m=pose_offset_m,
            fit_mesh=fit_mesh,
            mesh_scale=mesh_scale,
            ground_truth_spacing_m=ground_truth_spacing_m,
            image_size_px=image_size_px,
            scan_method=scan_method,
        )
        self.workspace = workspace
        self.finger_config = finger
        self.object_spec = self._objects.spec
        self.max_contacts = int(max_contacts)
        self.render_mode = render_mode
        self.contact_report = contact_report
        self.contact_noise_m = float(contact_noise_m)
        self.taxel_noise = float(taxel_noise)
        self.random_pose = bool(random_pose)
        self.pose_offset_m = float(pose_offset_m)
        self.fit_mesh = bool(fit_mesh)
        self.mesh_scale = mesh_scale
        self.ground_truth_spacing_m = float(ground_truth_spacing_m)
        self.image_size_px = int(image_size_px)
        self.scan_method = scan_method

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # gymnasium types a Dict space as a space of its sub-spaces, not of the observations it holds
        self.observation_space = cast(
            "spaces.Space[dict[str, np.ndarray]]", observation_space(self.workspace, self.max_contacts)
        )
        self._simulation = Simulation.for_workspace(
            self.workspace, gui=render_mode == "human", visuals=render_mode is not None
        )
        self._finger = Finger(self._simulation, self.workspace, self.finger_config)
        self._estimate = SurfaceEstimate(self.workspace)
        self._scene_key: str | None = None
        self.mesh: ObjectMesh | None = None
        self.truth: GroundTruth | None = None
        self._contacts_m = np.zeros((0, 3))
        self._on_object = np.zeros(0, dtype=bool)
        self._has_reset = False

    # -- conversions -------------------------------------------------------------------------

    def action_to_xy_m(self, action: np.ndarray) -> np.ndarray:
        """Waypoint (x, y) [m] of an action in [-1, 1]^2."""
        return self.workspace.action_to_xy_m(action)

    def xy_m_to_action(self, xy_m: np.ndarray) -> np.ndarray:
        """Action in [-1, 1]^2 (float32) whose waypoint is ``xy_m`` [m]."""
        return self.workspace.xy_m_to_action(xy_m).astype(np.float32)

    # -- gymnasium API -----------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode: the object drawn (and posed) from the env's RNG, no contacts.

        Args:
            seed: seeds the env's RNG (Gymnasium's ``np_random``) when given.
            options: ``{"object": spec}`` changes the object from this episode on (a spec as the
                ``object`` argument takes); no other option is known.

        Returns:
            The first observation and the info dict (class docstring, Info).

        Raises:
            ValueError: an unknown option, or a bad object spec (as at construction).
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"object"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; allowed: ['object']")
        if "object" in options:
            self._objects = self._object_source(options["object"])
            self.object_spec = self._objects.spec
        mesh = self._objects.draw(self.np_random)
        if mesh.cache_key() != self._scene_key:
            self._simulation.set_object(mesh.vertices_m, mesh.faces)
            # With the height-field scan the finger's surface comes from the mesh too, not from rays.
            heights_m: Callable[[np.ndarray], np.ndarray] | None = None
            if self.scan_method == "height_field":
                heights_m = functools.partial(surface_heights_m, vertices_m=mesh.vertices_m, faces=mesh.faces)
            self._finger.prepare_scene(mesh.cache_key(), heights_m)
            self.truth = ground_truth(
                self._finger,
                mesh.cache_key(),
                self.ground_truth_spacing_m,
                contact_report=self.contact_report,
                scan_method=self.scan_method,
                mesh=mesh,
            )
            self._scene_key = mesh.cache_key()
        self.mesh = mesh
        assert self.truth is not None  # scanned with the first scene
        self._finger.reset_hand()
        self._estimate.reset()
        self._estimate.benchmark_m = self.truth.surface_m
        self._contacts_m = np.zeros((0, 3))
        self._on_object = np.zeros(0, dtype=bool)
        self._total_robot_time_s = 0.0
        self._total_taps = 0
        self._start_rmse_mm = self._estimate.rmse_mm
        self._simulation.clear_contacts()
        self._has_reset = True
        info = {
            "rmse_mm": self._start_rmse_mm,
            "start_rmse_mm": self._start_rmse_mm,
            "object": mesh.name,
            "n_contacts": 0,
            "total_robot_time_s": 0.0,
            # v0's first keys, without units, for one more release
            "rmse": self._start_rmse_mm,
            "start_rmse": self._start_rmse_mm,
            "total_robot_time": 0.0,
        }
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Tap at the action's waypoint until a contact, add the contact to the reconstruction.

        Args:
            action: the waypoint, shape (2,) in [-1, 1] (clipped there); see Action Space.

        Returns:
            observation, reward (the RMSE reduction [mm]), terminated (always False), truncated
            (the budget of ``max_contacts`` spent) and the info dict (class docstring, Info).

        Raises:
            RuntimeError: before the first reset, or after the episode's last contact.
            ValueError: an action of another shape, or not finite.
        """
        if not self._has_reset:
            raise RuntimeError("call reset() before step()")
        if len(self._contacts_m) >= self.max_contacts:
            raise RuntimeError(f"the episode is over ({self.max_contacts} contacts); call reset()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,):
            raise ValueError(f"action must have shape (2,) (an x, y waypoint in [-1, 1]), got shape {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite (an x, y waypoint in [-1, 1]), got {action.tolist()}")
        clipped_action = np.clip(action, -1.0, 1.0)
        waypoint_m = self.workspace.action_to_xy_m(clipped_action)
        result = self._finger.tap(waypoint_m)
        contact_m, taxels = self._observe(result)

        rmse_before_mm = self._estimate.rmse_mm
        reward = self._estimate.add(contact_m)

        self._contacts_m = np.vstack([self._contacts_m, contact_m])
        self._on_object = np.append(self._on_object, result.on_object)
        self._total_robot_time_s += result.robot_time_s
        self._total_taps += result.taps
        truncated = len(self._contacts_m) >= self.max_contacts
        rmse_after_mm = self._estimate.rmse_mm
        info = {
            "rmse_mm": rmse_after_mm,
            "rmse_before_mm": rmse_before_mm,
            "start_rmse_mm": self._start_rmse_mm,
            "contact_m": contact_m.copy(),
            "waypoint_m": waypoint_m.copy(),
            "action_clipped": bool(np.any(clipped_action != action)),
            "on_object": result.on_object,
            "taps": result.taps,
            "robot_time_s": result.robot_time_s,
            "total_robot_time_s": self._total_robot_time_s,
            "total_taps": self._total_taps,
            "taxels": taxels,
            "force_n": result.force_n,
            "n_contacts": len(self._contacts_m),
            # v0's first keys, without units, for one more release
            "rmse": rmse_after_mm,
            "rmse_before": rmse_before_mm,
            "start_rmse": self._start_rmse_mm,
            "contact": contact_m.copy(),
            "waypoint": waypoint_m,
            "robot_time": result.robot_time_s,
            "total_robot_time": self._total_robot_time_s,
            "force": result.force_n,
        }
        if self.render_mode == "human":
            self._simulation.show_contacts(self._contacts_m, self._on_object)
        return self._observation(), float(reward), False, truncated, info

    def render(self) -> np.ndarray | None:
        """The scene with the contacts drawn (red on the object, blue on the table).

        Returns:
            With ``render_mode="rgb_array"`` an RGB image (image_size_px, image_size_px, 3) uint8;
            None otherwise (``"human"`` draws into the GUI; no render mode warns).
        """
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array' or 'human'")
            return None
        self._simulation.show_contacts(self._contacts_m, self._on_object)
        if self.render_mode == "rgb_array":
            target = (0.5 * self.workspace.size_x_m, 0.5 * self.workspace.size_y_m, 0.01)
            return self._simulation.render(self.image_size_px, self.image_size_px, target, 0.22, 35.0, -45.0)
        return None

    def close(self) -> None:
        """Disconnect the physics server; safe to call more than once."""
        simulation = getattr(self, "_simulation", None)
        if simulation is not None:
            simulation.close()
        super().close()

    # -- read-only state for agents that may use it (the oracle) and for tools ---------------

    @property
    def contacts_m(self) -> np.ndarray:
        """The contacts of this episode so far, shape (n, 3) [m]."""
        return self._contacts_m.copy()

    @property
    def on_object(self) -> np.ndarray:
        """Whether each contact so far touched the object, shape (n,)."""
        return self._on_object.copy()

    @property
    def reconstruction_m(self) -> np.ndarray:
        """The current reconstruction on the query grid, shape (N * N,) [m]."""
        return self._estimate.values_m.copy()

    @property
    def rmse(self) -> float:
        """The current RMSE against the benchmark surface [mm]."""
        return self._estimate.rmse_mm

    @property
    def surface_estimate(self) -> SurfaceEstimate:
        """The episode's surface estimate, scored against the benchmark surface: for its what-if
        queries (``rmse_if_added_mm``, ``values_if_added_m``), which leave it unchanged.

        The live object, not a copy (a copy per query would cost more than the query): read it,
        never ``add`` to it or ``reset`` it. Privileged, as ``truth`` is: for training labels
        (:mod:`tactile_env.privileged_labels`) and the oracle, never for an agent's observation.
        """
        return self._estimate

    # -- internals ---------------------------------------------------------------------------

    def _object_source(self, spec: str) -> ObjectSource:
        """Where the episodes' objects come from, for ``spec`` and this env's loading and pose settings."""
        return ObjectSource(
            spec,
            self.workspace,
            fit_mesh=self.fit_mesh,
            mesh_scale=self.mesh_scale,
            random_pose=self.random_pose,
            pose_offset_m=self.pose_offset_m,
        )

    def _observe(self, result: TapResult) -> tuple[np.ndarray, np.ndarray]:
        """The sensed contact (as ``contact_report`` says) and taxels, plus the configured noise."""
        contact_m = result.reported_m(self.contact_report).copy()
        taxels = result.taxels.copy()
        if self.contact_noise_m > 0.0:
            contact_m += self.np_random.normal(0.0, self.contact_noise_m, size=3)
        if self.taxel_noise > 0.0:
            taxels = np.clip(taxels + self.np_random.normal(0.0, self.taxel_noise, size=taxels.shape), 0.0, TAXEL_MAX)
        return contact_m, taxels

    def _observation(self) -> dict[str, np.ndarray]:
        return build_observation(self._contacts_m, self.workspace, self.max_contacts, self._estimate.values_m)
