"""The benchmark surface of an object and its cache (paper section V-A).

The paper sampled every object with the robot's finger on a 2.5 mm x 2.5 mm grid and used
the natural-neighbour interpolation of those contacts as the ground truth ("the best the
robot can do"). We do the same with the simulated finger: one noise-free tap at every node
of a ``spacing_m`` grid over the workspace (edges included), then the surface on the 80 x 80
query grid. The result depends on the object's geometry, the finger, the workspace and the
spacing; it is cached in memory and on disk under a hash of those and of
``GROUND_TRUTH_VERSION``, so it is computed once.

Two ways in: the env calls :func:`ground_truth` with its own finger, whose scene already holds
the object; tools that only need an object's benchmark surface call :func:`scan_object_spec`
with the env's arguments, which builds a headless simulation only when the scan is not cached.

Two scan methods (:data:`SCAN_METHODS`):

- ``"taps"`` (the default, the benchmark's): every node is a tap of the simulated finger
  (:meth:`tactile_env.finger.Finger.tap`), pybullet's contact queries included; about 1 s a scan.
- ``"height_field"``: the vertical tap computed from the mesh alone
  (:func:`tactile_env.vertical_tap.scan_contacts`): the exact first touch of the fingertip's
  collision hull, then the press and the contact of a tap that meets one contact point; about
  20 ms a scan (its contacts inserted into the table prior's triangulation rather than
  triangulated by qhull), for training on many new shapes. Where pybullet reports a single contact
  point it gives the per-tap result (to 0.05 mm); elsewhere it differs, by up to a few tenths of
  a millimetre with ``contact_report="fingertip"`` (pybullet's queries miss some contacts with
  mesh edges and corners, so the per-tap finger sinks into them) and by up to several millimetres
  with ``"surface"`` (which averages pybullet's contact points over the pressed pad); see
  :mod:`tactile_env.vertical_tap`. Its scans are stored under their own keys.

Guarantees of the cache:

- **In memory**: the 64 most recently used scans of the process (least recently used out first).
- **On disk**: ``ground_truth_<key>.npz`` in ``$TACTILE_ENV_CACHE_DIR`` if set, else
  ``~/.cache/tactile_env`` (about 0.1 MB per scan at the default spacing).
- **A file read from disk is untrusted.** A file that cannot be read (truncated, zeroed, not an
  .npz, pickled objects: it is loaded with ``allow_pickle=False``), lacks an array, or holds an
  array of the wrong shape or dtype (``grid_contacts_m`` float64 (n_scan_nodes, 3),
  ``grid_on_object`` bool (n_scan_nodes,), ``surface_m`` float64 (query_grid_n ** 2,)) or a
  non-finite value is recomputed and overwritten, with one ``RuntimeWarning`` that names the file
  and what was wrong. A damaged file never stops an env.
- **Writes are atomic and safe under concurrency** (``disk_cache.write_atomically``): any number of
  threads or processes may store the same scan at once.
- **The folder is bounded**: after each write the least recently used scans are removed until the
  ``ground_truth_*.npz`` files total at most 1 GB, or ``$TACTILE_ENV_CACHE_MAX_BYTES`` bytes, or
  the ``cache_max_bytes`` argument of :func:`ground_truth`. A read from disk counts as a use
  (it refreshes the file's modification time); a scan served from memory does not. The scan just
  written is never removed.
- :func:`cache_info` reports the folder, its scan count, total size and limit; :func:`clear_cache`
  empties it (and the memory cache).

Bump ``GROUND_TRUTH_VERSION`` whenever what would be stored changes (the tapping, the
simulated geometry, the interpolation) or a stored scan may be wrong: every older file is then
ignored, because the version enters the key, and being never read again it is evicted first.
Version 3: scans made after the 32nd mesh of a process could hold an earlier object's geometry
(a pybullet mesh-cache clash in ``sim.py``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from gymnasium.utils import seeding

from tactile_env import disk_cache
from tactile_env.bounded_cache import BoundedCache
from tactile_env.disk_cache import default_cache_dir
from tactile_env.finger import CONTACT_REPORTS, Finger, FingerConfig
from tactile_env.object_source import ObjectSource
from tactile_env.objects import ObjectMesh
from tactile_env.sim import Simulation
from tactile_env.surface_estimate import reconstruct_m
from tactile_env.validation import check_choice, check_integer, check_number
from tactile_env.vertical_tap import scan_contacts
from tactile_env.workspace import Workspace, scan_grid_xy_m

GROUND_TRUTH_VERSION = 3  # bump when the tapping or the interpolation changes what is stored, or it was wrong
_FILE_GLOB = "ground_truth_*.npz"
_MEMORY_CACHE: BoundedCache[str, GroundTruth] = BoundedCache(64)  # scans by cache key, about 0.1 MB each
#: The smallest and largest spacing of the benchmark scan's grid [m].
SPACING_RANGE_M = (0.0005, 0.02)
#: How far the height-field scan moves its sites for the interpolation, at most [m].
HEIGHT_FIELD_SITE_SHIFT_M = 1e-10
#: How a scan is made (module docstring): every node tapped in pybullet, or the vertical tap from the mesh.
SCAN_METHODS: tuple[str, ...] = ("taps", "height_field")
#: The env arguments that change an object's benchmark surface, as :func:`scan_object_spec` takes them.
SCAN_KWARGS: tuple[str, ...] = (
    "workspace",
    "finger",
    "contact_report",
    "fit_mesh",
    "mesh_scale",
    "random_pose",
    "pose_offset_m",
    "ground_truth_spacing_m",
    "scan_method",
)


@dataclass(frozen=True)
class GroundTruth:
    """The benchmark scan of one object.

    Attributes:
        grid_contacts_m: the scan's contacts, shape (n_grid, 3) [m], world frame.
        grid_on_object: whether each contact touched the object, shape (n_grid,).
        surface_m: the benchmark surface on the workspace's query grid, shape (N * N,) [m], x-major.
        spacing_m: the scan's grid spacing [m].
    """

    grid_contacts_m: np.ndarray
    grid_on_object: np.ndarray
    surface_m: np.ndarray
    spacing_m: float

    def __post_init__(self) -> None:
        # One scan is shared by every env of the process through the cache: nobody may change it.
        for array in (self.grid_contacts_m, self.grid_on_object, self.surface_m):
            array.flags.writeable = False


def cache_key(
    object_key: str,
    finger: FingerConfig,
    workspace: Workspace,
    spacing_m: float,
    contact_report: str = "surface",
    scan_method: str = "taps",
) -> str:
    """A hash of everything the benchmark surface depends on.

    Args:
        object_key: identifies the object's geometry and pose (``ObjectMesh.cache_key()``).
        finger: the fingertip that scans.
        workspace: the workspace scanned.
        spacing_m: scan grid spacing [m].
        contact_report: how the scan's contacts are reported (:data:`tactile_env.finger.CONTACT_REPORTS`).
        scan_method: how the scan is made (:data:`SCAN_METHODS`).

    Returns:
        The key, a hex digest.
    """
    description: dict[str, Any] = {
        "version": GROUND_TRUTH_VERSION,
        "object": object_key,
        "contact_report": contact_report,
        "finger": dataclasses.asdict(finger),
        # The geometry actually simulated, so a change of how it is built also invalidates the cache.
        "finger_geometry": hashlib.sha1(np.round(finger.hull_vertices_m(), 9).tobytes()).hexdigest(),
        "workspace": dataclasses.asdict(workspace),
        "spacing_m": spacing_m,
    }
    if scan_method != "taps":
        # Only the other methods enter the key, so the per-tap scans stored so far keep theirs.
        description["scan_method"] = scan_method
    return hashlib.sha1(json.dumps(description, sort_keys=True).encode()).hexdigest()


def ground_truth(
    finger: Finger,
    object_key: str,
    spacing_m: float = 0.0025,
    cache_dir: Path | None = None,
    cache_max_bytes: int | None = None,
    contact_report: str = "surface",
    *,
    scan_method: str = "taps",
    mesh: ObjectMesh | None = None,
) -> GroundTruth:
    """The benchmark surface of the object now in the finger's scene; from the cache when it is there.

    Args:
        finger: the finger, with its scene prepared for the object (``Finger.prepare_scene``).
        object_key: identifies the object's geometry and pose (``ObjectMesh.cache_key()``).
        spacing_m: scan grid spacing [m] (the paper's 2.5 mm).
        cache_dir: disk cache folder; None for :func:`default_cache_dir`.
        cache_max_bytes: bound on the disk cache's scans [bytes]; None for
            ``$TACTILE_ENV_CACHE_MAX_BYTES`` or 1 GB.
        contact_report: how the scan's contacts are reported, a key of
            :data:`tactile_env.finger.CONTACT_REPORTS`: the benchmark is scanned the way the
            episode's contacts are reported, so that it stays "the best the robot can do".
        scan_method: how the scan is made, a key of :data:`SCAN_METHODS` (module docstring).
        mesh: the object in the finger's scene; ``"height_field"`` scans it, ``"taps"`` needs none.

    Returns:
        The object's scan.

    Raises:
        ValueError: ``cache_max_bytes`` or ``$TACTILE_ENV_CACHE_MAX_BYTES`` is not a
            non-negative integer (checked before any scan, so a bad setting costs nothing); an
            unknown ``contact_report`` or ``scan_method``; ``"height_field"`` without a mesh.
    """
    limit_bytes = disk_cache.max_bytes(cache_max_bytes)
    check_choice("contact_report", contact_report, CONTACT_REPORTS)
    check_choice("scan_method", scan_method, SCAN_METHODS)
    scan: Callable[[], GroundTruth]
    if scan_method == "taps":

        def scan() -> GroundTruth:
            return compute_ground_truth(finger, spacing_m, contact_report)

    else:
        if mesh is None:
            raise ValueError('scan_method="height_field" scans the mesh: pass mesh=')
        scanned = mesh

        def scan() -> GroundTruth:
            return compute_height_field_truth(scanned, finger.config, finger.workspace, spacing_m, contact_report)

    key = cache_key(object_key, finger.config, finger.workspace, spacing_m, contact_report, scan_method)
    return _cached_scan(key, finger.workspace, spacing_m, scan, cache_dir or default_cache_dir(), limit_bytes)


def scan_object_spec(
    object_spec: str,
    *,
    seed: int | None = None,
    workspace: Workspace | None = None,
    finger: FingerConfig | None = None,
    contact_report: str = "surface",
    fit_mesh: bool = True,
    mesh_scale: float | None = None,
    random_pose: bool = False,
    pose_offset_m: float = 0.01,
    ground_truth_spacing_m: float = 0.0025,
    scan_method: str = "taps",
) -> GroundTruth:
    """The benchmark surface of an object spec, as ``TactileExploreEnv(object_spec, **scan_kwargs)`` scans it.

    The object is drawn as the env's first episode after ``reset(seed=seed)`` draws it (a family's
    shape and the random pose come from a generator seeded with ``seed``), so the result is that
    env's ``truth``. From the cache when it is there; otherwise a headless :class:`Simulation`
    and a :class:`Finger` are built for a per-tap scan alone, and closed after it (a height-field
    scan needs no simulation).

    Args:
        object_spec: the env's ``object`` (a built-in, a mesh file, ``random:K``, or a family).
        seed: the seed of the env's ``reset``; it matters only for a family or ``random_pose``
            (None: fresh entropy, as ``reset()`` without a seed).
        workspace: the env's ``workspace`` (None: the paper's).
        finger: the env's ``finger`` (None: the default :class:`FingerConfig`).
        contact_report: the env's ``contact_report``, a key of :data:`tactile_env.finger.CONTACT_REPORTS`.
        fit_mesh: the env's ``fit_mesh`` (mesh files only).
        mesh_scale: the env's ``mesh_scale`` (mesh files only).
        random_pose: the env's ``random_pose``.
        pose_offset_m: the env's ``pose_offset_m`` [m].
        ground_truth_spacing_m: the env's ``ground_truth_spacing_m``, the scan's spacing [m].
        scan_method: the env's ``scan_method``, a key of :data:`SCAN_METHODS` (module docstring).

    Returns:
        The object's scan.

    The env's other arguments (``max_contacts``, the noises, the rendering) do not change its
    benchmark surface; :data:`SCAN_KWARGS` names the ones that do, to pick them out of env kwargs.

    Raises:
        TypeError, ValueError: an argument the env would refuse too, with the env's message.
        FileNotFoundError: a mesh file that does not exist.
    """
    limit_bytes = disk_cache.max_bytes()
    workspace, finger = check_scan_arguments(workspace, finger, contact_report, ground_truth_spacing_m, scan_method)
    if seed is not None:
        check_integer("seed", seed, 0)
    source = ObjectSource(
        object_spec,
        workspace,
        fit_mesh=fit_mesh,
        mesh_scale=mesh_scale,
        random_pose=random_pose,
        pose_offset_m=pose_offset_m,
    )
    mesh = source.draw(seeding.np_random(seed)[0])
    spacing_m = float(ground_truth_spacing_m)

    def scan() -> GroundTruth:
        if scan_method == "height_field":
            return compute_height_field_truth(mesh, finger, workspace, spacing_m, contact_report)
        simulation = Simulation.for_workspace(workspace)
        try:
            simulation.set_object(mesh.vertices_m, mesh.faces)
            scanner = Finger(simulation, workspace, finger)
            scanner.prepare_scene(mesh.cache_key())
            return compute_ground_truth(scanner, spacing_m, contact_report)
        finally:
            simulation.close()

    key = cache_key(mesh.cache_key(), finger, workspace, spacing_m, contact_report, scan_method)
    return _cached_scan(key, workspace, spacing_m, scan, default_cache_dir(), limit_bytes)


def check_scan_arguments(
    workspace: Any, finger: Any, contact_report: Any, spacing_m: Any, scan_method: Any = "taps"
) -> tuple[Workspace, FingerConfig]:
    """The checks of the scan's arguments (the env's too).

    Args:
        workspace: a :class:`Workspace`, or None for the default.
        finger: a :class:`FingerConfig`, or None for the default.
        contact_report: a key of :data:`tactile_env.finger.CONTACT_REPORTS`.
        spacing_m: the scan's grid spacing [m].
        scan_method: a key of :data:`SCAN_METHODS`.

    Returns:
        The workspace and the finger, defaults filled in.

    Raises:
        TypeError: ``workspace`` or ``finger`` is neither None nor of its type.
        ValueError: ``contact_report`` is not one of :data:`tactile_env.finger.CONTACT_REPORTS`,
            ``spacing_m`` lies outside :data:`SPACING_RANGE_M`, or ``scan_method`` is not one of
            :data:`SCAN_METHODS`.
    """
    if workspace is not None and not isinstance(workspace, Workspace):
        raise TypeError(f"workspace must be a tactile_env.Workspace or None, got {type(workspace).__name__}")
    if finger is not None and not isinstance(finger, FingerConfig):
        raise TypeError(f"finger must be a tactile_env.finger.FingerConfig or None, got {type(finger).__name__}")
    check_choice("contact_report", contact_report, CONTACT_REPORTS)
    low_m, high_m = SPACING_RANGE_M
    if check_number("ground_truth_spacing_m", spacing_m, low_m, unit="m") > high_m:
        raise ValueError(f"ground_truth_spacing_m must lie in [{low_m}, {high_m}] m, got {spacing_m!r}")
    check_choice("scan_method", scan_method, SCAN_METHODS)
    return (
        Workspace() if workspace is None else workspace,
        FingerConfig() if finger is None else finger,
    )


def _cached_scan(
    key: str,
    workspace: Workspace,
    spacing_m: float,
    scan: Callable[[], GroundTruth],
    cache_dir: Path,
    limit_bytes: int,
) -> GroundTruth:
    """The scan stored under ``key``, in memory or in ``cache_dir``; else ``scan()``, stored in both."""
    truth = _MEMORY_CACHE.get(key)
    if truth is not None:
        return truth
    path = cache_dir / f"ground_truth_{key}.npz"
    truth = _load(path, workspace, spacing_m)
    if truth is None:
        truth = scan()
        _store(path, truth, limit_bytes)
    _MEMORY_CACHE.put(key, truth)
    return truth


def cache_info(cache_dir: Path | None = None) -> disk_cache.FolderInfo:
    """The disk cache of scans: ``{"cache_dir": Path, "n_files": int, "total_bytes": int, "max_bytes": int}``.

    Args:
        cache_dir: disk cache folder; None for :func:`default_cache_dir`. A missing folder is empty.
    """
    return disk_cache.folder_info(cache_dir or default_cache_dir(), _FILE_GLOB, disk_cache.max_bytes())


def clear_cache(cache_dir: Path | None = None) -> int:
    """Remove every stored scan from the disk folder and the process's memory; returns the files removed.

    Args:
        cache_dir: disk cache folder; None for :func:`default_cache_dir`.
    """
    _MEMORY_CACHE.clear()
    return disk_cache.remove_files(cache_dir or default_cache_dir(), _FILE_GLOB)


def compute_ground_truth(finger: Finger, spacing_m: float, contact_report: str = "surface") -> GroundTruth:
    """Scan the object with noise-free taps on the grid and interpolate onto the query grid.

    Args:
        finger: the finger, in the scene of the object.
        spacing_m: the scan's grid spacing [m].
        contact_report: a key of :data:`tactile_env.finger.CONTACT_REPORTS`: which position of
            each tap is the scan's contact, the touched surface point or the fingertip at detection.

    Returns:
        The scan and the surface it gives on the query grid.
    """
    workspace = finger.workspace
    nodes = scan_grid_xy_m(workspace, spacing_m)
    results = [finger.tap(node) for node in nodes]
    finger.reset_hand()
    contacts = np.array([r.reported_m(contact_report) for r in results])
    on_object = np.array([r.on_object for r in results])
    surface = reconstruct_m(workspace, contacts)
    return GroundTruth(grid_contacts_m=contacts, grid_on_object=on_object, surface_m=surface, spacing_m=spacing_m)


def compute_height_field_truth(
    mesh: ObjectMesh, finger: FingerConfig, workspace: Workspace, spacing_m: float, contact_report: str = "surface"
) -> GroundTruth:
    """Scan the object by the vertical tap computed from its mesh, and interpolate onto the query grid.

    Args:
        mesh: the object, resting on the table.
        finger: the fingertip.
        workspace: the workspace scanned.
        spacing_m: the scan's grid spacing [m].
        contact_report: a key of :data:`tactile_env.finger.CONTACT_REPORTS` (as :func:`compute_ground_truth`).

    Returns:
        The scan and the surface it gives on the query grid.
    """
    nodes = scan_grid_xy_m(workspace, spacing_m)
    contacts, on_object = scan_contacts(nodes, mesh.vertices_m, mesh.faces, finger, contact_report)
    # The interpolation's sites are moved by at most HEIGHT_FIELD_SITE_SHIFT_M, a fixed pattern far
    # below the scan's precision: the nodes of a regular grid are cocircular four by four, which
    # doubles the time qhull takes to triangulate them. The stored contacts are not moved.
    shifted = contacts.copy()
    shifted[:, :2] += HEIGHT_FIELD_SITE_SHIFT_M * _site_shifts(len(contacts))
    # The contacts come node by node, each near the one before: inserted into the table prior's
    # triangulation they cost a third of qhull's triangulation of them all.
    surface = reconstruct_m(workspace, shifted, insert_into_prior=True)
    return GroundTruth(grid_contacts_m=contacts, grid_on_object=on_object, surface_m=surface, spacing_m=spacing_m)


def _site_shifts(n: int) -> np.ndarray:
    """A fixed pattern of n offsets (n, 2) in [-1, 1]^2, the same at every call (an additive recurrence)."""
    index = np.arange(1, n + 1)[:, None]
    return 2.0 * ((index * np.array([0.6180339887498949, 0.7548776662466927])) % 1.0) - 1.0


def _expected_arrays(workspace: Workspace, spacing_m: float) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """The dtype and shape of every array a scan file must hold."""
    n_scan_nodes = len(scan_grid_xy_m(workspace, spacing_m))
    return {
        "grid_contacts_m": (np.dtype(np.float64), (n_scan_nodes, 3)),
        "grid_on_object": (np.dtype(np.bool_), (n_scan_nodes,)),
        "surface_m": (np.dtype(np.float64), (workspace.query_grid_n**2,)),
    }


def _problems(arrays: dict[str, np.ndarray], expected: dict[str, tuple[np.dtype, tuple[int, ...]]]) -> list[str]:
    """What is wrong with the arrays read from a scan file; empty when they can be used."""
    problems = []
    for name, (dtype, shape) in expected.items():
        array = arrays[name]
        if array.dtype != dtype:
            problems.append(f"{name} has dtype {array.dtype}, expected {dtype}")
        elif array.shape != shape:
            problems.append(f"{name} has shape {array.shape}, expected {shape}")
        elif dtype.kind == "f" and not np.isfinite(array).all():
            problems.append(f"{name} holds {np.count_nonzero(~np.isfinite(array))} non-finite values")
    return problems


def _load(path: Path, workspace: Workspace, spacing_m: float) -> GroundTruth | None:
    """The scan stored in ``path``; None when there is none, or (with a warning) when it is damaged."""
    expected = _expected_arrays(workspace, spacing_m)
    try:
        # Opened here, not by np.load, which leaves its own handle open when the zip is damaged.
        with open(path, "rb") as stream, np.load(stream, allow_pickle=False) as data:
            missing = [name for name in expected if name not in data.files]
            arrays = {name: data[name] for name in expected if name in data.files}
    except FileNotFoundError:
        return None
    except Exception as error:
        # Whatever fails while reading a file from disk (BadZipFile, EOFError, zlib.error, a pickle
        # refused, a lone .npy) means the file is damaged: recompute it, never crash.
        problems = [f"it cannot be read as .npz ({type(error).__name__}: {error})"]
    else:
        problems = [f"it lacks the arrays {missing}"] if missing else _problems(arrays, expected)
    if problems:
        warnings.warn(
            f"the ground-truth cache file {path} is damaged: {'; '.join(problems)}; recomputing and overwriting it",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    disk_cache.mark_used(path)
    return GroundTruth(spacing_m=spacing_m, **arrays)


def _store(path: Path, truth: GroundTruth, limit_bytes: int) -> None:
    """Write the scan to ``path`` atomically, then keep the folder within ``limit_bytes``."""

    def write(stream: BinaryIO) -> None:
        np.savez(
            stream,
            grid_contacts_m=truth.grid_contacts_m,
            grid_on_object=truth.grid_on_object,
            surface_m=truth.surface_m,
        )

    try:
        disk_cache.write_atomically(path, write)
    except OSError as error:
        # A read-only home still works, only without the disk cache.
        warnings.warn(f"could not write the ground-truth cache {path}: {error}", RuntimeWarning, stacklevel=3)
        return
    disk_cache.evict_least_recently_used(path.parent, _FILE_GLOB, limit_bytes, keep=path)
