"""The benchmark surface of an object and its cache (paper section V-A).

The paper sampled every object with the robot's finger on a 2.5 mm x 2.5 mm grid and used
the natural-neighbour interpolation of those contacts as the ground truth ("the best the
robot can do"). We do the same with the simulated finger: one noise-free tap at every node
of a ``spacing_m`` grid over the workspace (edges included), then the surface on the 80 x 80
query grid. The result depends on the object's geometry, the finger, the workspace and the
spacing; it is cached in memory and on disk under that key, so it is computed once.

The disk cache lives in ``$TACTILE_ENV_CACHE_DIR`` if set, else ``~/.cache/tactile_env``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile_env.finger import Finger
from tactile_env.reconstruction import natural_neighbour, padding_points
from tactile_env.workspace import scan_grid_xy_m

GROUND_TRUTH_VERSION = 2  # bump when the tapping or the interpolation changes what is stored
_MEMORY_CACHE: dict[str, GroundTruth] = {}
_MEMORY_CACHE_LIMIT = 64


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


def default_cache_dir() -> Path:
    """Where ground truths are stored between processes."""
    configured = os.environ.get("TACTILE_ENV_CACHE_DIR")
    return Path(configured) if configured else Path.home() / ".cache" / "tactile_env"


def cache_key(object_key: str, finger: Finger, spacing_m: float) -> str:
    """A hash of everything the benchmark surface depends on."""
    description = {
        "version": GROUND_TRUTH_VERSION,
        "object": object_key,
        "finger": dataclasses.asdict(finger.config),
        # The geometry actually simulated, so a change of how it is built also invalidates the cache.
        "finger_geometry": hashlib.sha1(np.round(finger.hull_vertices_m, 9).tobytes()).hexdigest(),
        "workspace": dataclasses.asdict(finger.workspace),
        "spacing_m": spacing_m,
    }
    return hashlib.sha1(json.dumps(description, sort_keys=True).encode()).hexdigest()


def ground_truth(
    finger: Finger, object_key: str, spacing_m: float = 0.0025, cache_dir: Path | None = None
) -> GroundTruth:
    """The benchmark surface of the object now in the finger's scene; from the cache when it is there.

    Args:
        finger: the finger, with its scene prepared for the object (``Finger.prepare_scene``).
        object_key: identifies the object's geometry and pose (``ObjectMesh.cache_key()``).
        spacing_m: scan grid spacing [m] (the paper's 2.5 mm).
        cache_dir: disk cache folder; None for :func:`default_cache_dir`.
    """
    key = cache_key(object_key, finger, spacing_m)
    if key in _MEMORY_CACHE:
        return _MEMORY_CACHE[key]
    path = (cache_dir or default_cache_dir()) / f"ground_truth_{key}.npz"
    truth = _load(path, spacing_m)
    if truth is None:
        truth = compute_ground_truth(finger, spacing_m)
        _store(path, truth)
    if len(_MEMORY_CACHE) >= _MEMORY_CACHE_LIMIT:
        _MEMORY_CACHE.pop(next(iter(_MEMORY_CACHE)))
    _MEMORY_CACHE[key] = truth
    return truth


def compute_ground_truth(finger: Finger, spacing_m: float) -> GroundTruth:
    """Scan the object with noise-free taps on the grid and interpolate onto the query grid."""
    workspace = finger.workspace
    nodes = scan_grid_xy_m(workspace, spacing_m)
    results = [finger.tap(node) for node in nodes]
    finger.reset_hand()
    contacts = np.array([r.contact_m for r in results])
    on_object = np.array([r.on_object for r in results])
    padding = padding_points(workspace.low_xy_m, workspace.high_xy_m)
    sites = np.vstack([padding, contacts[:, :2]])
    values = np.concatenate([np.zeros(len(padding)), contacts[:, 2]])
    surface = natural_neighbour(sites, values, workspace.query_xy_m)
    return GroundTruth(grid_contacts_m=contacts, grid_on_object=on_object, surface_m=surface, spacing_m=spacing_m)


def _load(path: Path, spacing_m: float) -> GroundTruth | None:
    if not path.exists():
        return None
    try:
        with np.load(path) as data:
            return GroundTruth(
                grid_contacts_m=data["grid_contacts_m"],
                grid_on_object=data["grid_on_object"],
                surface_m=data["surface_m"],
                spacing_m=spacing_m,
            )
    except (OSError, KeyError, ValueError):
        # A truncated or foreign file: recompute and overwrite it rather than fail.
        return None


def _store(path: Path, truth: GroundTruth) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(
            temporary,
            grid_contacts_m=truth.grid_contacts_m,
            grid_on_object=truth.grid_on_object,
            surface_m=truth.surface_m,
        )
        os.replace(temporary, path)  # atomic, so parallel workers never read half a file
    except OSError as error:
        # A read-only home still works, only without the disk cache.
        warnings.warn(f"could not write the ground-truth cache {path}: {error}", RuntimeWarning, stacklevel=3)
