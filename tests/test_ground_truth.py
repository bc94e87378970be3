"""The benchmark scan: its cache key, its disk cache, and what it contains."""

import numpy as np

from tactile_env import ground_truth as gt
from tactile_env.finger import Finger, FingerConfig
from tactile_env.objects import make_object
from tactile_env.sim import Simulation
from tactile_env.workspace import Workspace


def _finger(config=None):
    workspace = Workspace()
    simulation = Simulation()
    mesh = make_object("block", workspace)
    simulation.set_object(mesh.vertices_m, mesh.faces)
    finger = Finger(simulation, workspace, config or FingerConfig())
    finger.prepare_scene(mesh.cache_key())
    return finger, mesh, simulation


def test_cache_key_follows_the_finger_and_the_spacing():
    finger, mesh, simulation = _finger()
    other, _, other_simulation = _finger(FingerConfig(force_threshold_n=0.2))
    key = gt.cache_key(mesh.cache_key(), finger, 0.0025)
    assert key == gt.cache_key(mesh.cache_key(), finger, 0.0025)
    assert key != gt.cache_key(mesh.cache_key(), other, 0.0025)
    assert key != gt.cache_key(mesh.cache_key(), finger, 0.005)
    assert key != gt.cache_key("another object", finger, 0.0025)
    simulation.close()
    other_simulation.close()


def test_scan_is_stored_and_read_back_from_disk(tmp_path):
    finger, mesh, simulation = _finger()
    truth = gt.ground_truth(finger, mesh.cache_key(), spacing_m=0.01, cache_dir=tmp_path)
    files = list(tmp_path.glob("ground_truth_*.npz"))
    assert len(files) == 1
    gt._MEMORY_CACHE.clear()
    again = gt.ground_truth(finger, mesh.cache_key(), spacing_m=0.01, cache_dir=tmp_path)
    np.testing.assert_array_equal(truth.surface_m, again.surface_m)
    # The scan covers the grid, touches the block where it is, and the table elsewhere.
    nodes = gt.scan_grid_xy_m(finger.workspace, 0.01)
    assert truth.grid_contacts_m.shape == (len(nodes), 3)
    assert truth.grid_on_object.any() and not truth.grid_on_object.all()
    assert np.all(np.abs(truth.grid_contacts_m[~truth.grid_on_object, 2]) < 0.0005)
    assert abs(truth.grid_contacts_m[:, 2].max() - mesh.height_m) < 0.0005
    simulation.close()


def test_a_corrupt_cache_file_is_recomputed(tmp_path):
    finger, mesh, simulation = _finger()
    key = gt.cache_key(mesh.cache_key(), finger, 0.01)
    (tmp_path / f"ground_truth_{key}.npz").write_bytes(b"not an npz file")
    gt._MEMORY_CACHE.clear()
    truth = gt.ground_truth(finger, mesh.cache_key(), spacing_m=0.01, cache_dir=tmp_path)
    assert np.isfinite(truth.surface_m).all() and truth.surface_m.max() > 0.02
    simulation.close()
