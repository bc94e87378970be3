"""The benchmark scan: its cache key, its disk cache (damage, concurrent writes, bound), and what it contains."""

import multiprocessing
import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from tactile_env import disk_cache
from tactile_env import ground_truth as gt
from tactile_env.bounded_cache import BoundedCache
from tactile_env.env import TactileExploreEnv
from tactile_env.finger import Finger, FingerConfig
from tactile_env.objects import make_object
from tactile_env.sim import Simulation
from tactile_env.workspace import Workspace, scan_grid_xy_m

FAKE_SPACING_M = 0.02  # for tests where the scan itself is not the point: a 7 x 6 grid
REAL_SPACING_M = 0.01  # a real scan of 14 x 11 taps


def _finger(config=None):
    workspace = Workspace()
    simulation = Simulation()
    mesh = make_object("block", workspace)
    simulation.set_object(mesh.vertices_m, mesh.faces)
    finger = Finger(simulation, workspace, config or FingerConfig())
    finger.prepare_scene(mesh.cache_key())
    return finger, mesh, simulation


@pytest.fixture(scope="module")
def scene():
    finger, mesh, simulation = _finger()
    yield finger, mesh
    simulation.close()


@pytest.fixture(autouse=True)
def empty_memory_cache():
    # Each test sees the disk, never a scan another test left in memory.
    gt._MEMORY_CACHE.clear()
    yield
    gt._MEMORY_CACHE.clear()


def _fake_truth(workspace, spacing_m):
    """A valid scan of a ramp, without tapping: for tests of the cache rather than of the scan."""
    nodes = scan_grid_xy_m(workspace, spacing_m)
    contacts = np.column_stack([nodes, 0.01 + 0.1 * nodes[:, 0]])
    surface = 0.01 + 0.1 * workspace.query_xy_m[:, 0]
    return gt.GroundTruth(contacts, nodes[:, 0] > 0.05, surface, spacing_m)


def _fake_scan(finger, spacing_m, contact_report="surface"):
    return _fake_truth(finger.workspace, spacing_m)


def _assert_same(truth, expected):
    for name in ("grid_contacts_m", "grid_on_object", "surface_m"):
        assert getattr(truth, name).dtype == getattr(expected, name).dtype, name
        np.testing.assert_array_equal(getattr(truth, name), getattr(expected, name), err_msg=name)
    assert truth.spacing_m == expected.spacing_m


def _key(object_key, finger, spacing_m, contact_report="surface"):
    return gt.cache_key(object_key, finger.config, finger.workspace, spacing_m, contact_report)


def _load_recording_warnings(finger, object_key, spacing_m, cache_dir):
    gt._MEMORY_CACHE.clear()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        truth = gt.ground_truth(finger, object_key, spacing_m=spacing_m, cache_dir=cache_dir)
    return truth, caught


def _load_without_warnings(finger, object_key, spacing_m, cache_dir):
    gt._MEMORY_CACHE.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return gt.ground_truth(finger, object_key, spacing_m=spacing_m, cache_dir=cache_dir)


def test_cache_key_follows_the_finger_the_spacing_and_the_version(monkeypatch):
    finger, mesh, simulation = _finger()
    other, _, other_simulation = _finger(FingerConfig(force_threshold_n=0.2))
    key = _key(mesh.cache_key(), finger, 0.0025)
    assert key == _key(mesh.cache_key(), finger, 0.0025)
    assert key != _key(mesh.cache_key(), other, 0.0025)
    assert key != _key(mesh.cache_key(), finger, 0.005)
    assert key != _key("another object", finger, 0.0025)
    # The per-tap scans keep the key they had before scan methods existed; the height field has its own.
    assert key == gt.cache_key(mesh.cache_key(), finger.config, finger.workspace, 0.0025, "surface", "taps")
    assert key != gt.cache_key(mesh.cache_key(), finger.config, finger.workspace, 0.0025, "surface", "height_field")
    # A version bump must hide every file stored before it (version 3 retired the mesh-clash scans).
    monkeypatch.setattr(gt, "GROUND_TRUTH_VERSION", gt.GROUND_TRUTH_VERSION - 1)
    assert key != _key(mesh.cache_key(), finger, 0.0025)
    simulation.close()
    other_simulation.close()


def test_scan_is_stored_and_read_back_from_disk(tmp_path, scene):
    finger, mesh = scene
    truth = gt.ground_truth(finger, mesh.cache_key(), spacing_m=REAL_SPACING_M, cache_dir=tmp_path)
    files = list(tmp_path.glob("ground_truth_*.npz"))
    assert len(files) == 1
    gt._MEMORY_CACHE.clear()
    again = gt.ground_truth(finger, mesh.cache_key(), spacing_m=REAL_SPACING_M, cache_dir=tmp_path)
    _assert_same(again, truth)
    # The scan covers the grid, touches the block where it is, and the table elsewhere.
    nodes = gt.scan_grid_xy_m(finger.workspace, REAL_SPACING_M)
    assert truth.grid_contacts_m.shape == (len(nodes), 3)
    assert truth.grid_on_object.any() and not truth.grid_on_object.all()
    assert np.all(np.abs(truth.grid_contacts_m[~truth.grid_on_object, 2]) < 0.0005)
    assert abs(truth.grid_contacts_m[:, 2].max() - mesh.height_m) < 0.0005


def test_a_damaged_cache_file_is_rescanned_by_the_finger_and_repaired(tmp_path, scene):
    finger, mesh = scene
    gt.ground_truth(finger, mesh.cache_key(), spacing_m=REAL_SPACING_M, cache_dir=tmp_path)
    (path,) = tmp_path.glob("ground_truth_*.npz")
    content = path.read_bytes()
    path.write_bytes(content[: len(content) // 2])
    truth, caught = _load_recording_warnings(finger, mesh.cache_key(), REAL_SPACING_M, tmp_path)
    assert [w.category for w in caught] == [RuntimeWarning]
    assert str(path) in str(caught[0].message)
    fresh = gt.compute_ground_truth(finger, REAL_SPACING_M)
    _assert_same(truth, fresh)
    assert truth.surface_m.max() > 0.02
    _assert_same(_load_without_warnings(finger, mesh.cache_key(), REAL_SPACING_M, tmp_path), fresh)


def _resave(path, **changes):
    """Rewrite the scan file with some arrays replaced (or, for None, removed)."""
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    arrays.update(changes)
    np.savez(path, **{name: array for name, array in arrays.items() if array is not None})


def _contacts(path):
    with np.load(path) as data:
        return data["grid_contacts_m"]


DAMAGES = {
    "truncated": (lambda path: path.write_bytes(path.read_bytes()[:300]), "cannot be read"),
    "empty": (lambda path: path.write_bytes(b""), "cannot be read"),
    "zero-filled": (lambda path: path.write_bytes(bytes(path.stat().st_size)), "cannot be read"),
    "random bytes": (
        lambda path: path.write_bytes(np.random.default_rng(7).bytes(path.stat().st_size)),
        "cannot be read",
    ),
    "wrong shape": (lambda path: _resave(path, grid_contacts_m=_contacts(path)[:-1]), "shape"),
    "wrong dtype": (lambda path: _resave(path, grid_on_object=np.ones(42, dtype=np.int8)), "dtype"),
    "float32 surface": (lambda path: _resave(path, surface_m=np.zeros(6400, dtype=np.float32)), "dtype"),
    "object array": (lambda path: _resave(path, surface_m=np.array([None] * 6400, dtype=object)), "cannot be read"),
    "NaN surface": (lambda path: _resave(path, surface_m=np.full(6400, np.nan)), "non-finite"),
    "infinite contact": (lambda path: _resave(path, grid_contacts_m=np.full((42, 3), np.inf)), "non-finite"),
    "missing key": (lambda path: _resave(path, grid_on_object=None), "lacks"),
}


@pytest.mark.parametrize("damage", DAMAGES)
def test_a_damaged_cache_file_warns_once_naming_it_and_is_recomputed(tmp_path, monkeypatch, scene, damage):
    finger, _ = scene
    monkeypatch.setattr(gt, "compute_ground_truth", _fake_scan)
    fresh = _fake_scan(finger, FAKE_SPACING_M)
    assert len(fresh.surface_m) == 6400 and len(fresh.grid_on_object) == 42  # what DAMAGES assumes
    gt.ground_truth(finger, "ramp", spacing_m=FAKE_SPACING_M, cache_dir=tmp_path)
    (path,) = tmp_path.glob("ground_truth_*.npz")
    corrupt, reason = DAMAGES[damage]
    corrupt(path)
    truth, caught = _load_recording_warnings(finger, "ramp", FAKE_SPACING_M, tmp_path)
    assert [w.category for w in caught] == [RuntimeWarning], [str(w.message) for w in caught]
    message = str(caught[0].message)
    assert str(path) in message and reason in message, message
    _assert_same(truth, fresh)
    # The file was overwritten: the next process reads it without a warning.
    _assert_same(_load_without_warnings(finger, "ramp", FAKE_SPACING_M, tmp_path), fresh)


def _store_repeatedly(path, n_writes):
    """Store one scan ``n_writes`` times; any warning (a failed write) is an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(n_writes):
            gt._store(path, _fake_truth(Workspace(), FAKE_SPACING_M), disk_cache.DEFAULT_MAX_BYTES)


def _assert_one_valid_scan_file(folder, path):
    # No temporary file is left behind, and the one file is a complete scan.
    assert [entry.name for entry in folder.iterdir()] == [path.name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        truth = gt._load(path, Workspace(), FAKE_SPACING_M)
    _assert_same(truth, _fake_truth(Workspace(), FAKE_SPACING_M))


def test_threads_storing_one_scan_at_once_all_succeed(tmp_path):
    # Threads share the process id, so they also test that temporary names are unique per writer.
    path = tmp_path / "ground_truth_same.npz"
    with ThreadPoolExecutor(max_workers=8) as pool:
        list(pool.map(lambda _: _store_repeatedly(path, 10), range(16)))
    _assert_one_valid_scan_file(tmp_path, path)


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_processes_storing_one_scan_at_once_all_succeed(tmp_path):
    path = tmp_path / "ground_truth_same.npz"
    context = multiprocessing.get_context("fork")
    processes = [context.Process(target=_store_repeatedly, args=(path, 20)) for _ in range(4)]
    for process in processes:
        process.start()
    for process in processes:
        process.join(timeout=60)
    assert [process.exitcode for process in processes] == [0] * 4
    _assert_one_valid_scan_file(tmp_path, path)


def _write(path, n_bytes, mtime_s):
    path.write_bytes(bytes(n_bytes))
    os.utime(path, (mtime_s, mtime_s))


def test_eviction_removes_the_least_recently_used_scans_first(tmp_path):
    for i in range(1, 6):
        _write(tmp_path / f"ground_truth_{i}.npz", 100, mtime_s=1000 * i)
    _write(tmp_path / "notes.txt", 1000, mtime_s=1)  # not a scan: neither counted nor removed
    _write(tmp_path / ".ground_truth_6.npz.1.abc.tmp", 1000, mtime_s=1)  # a write in progress
    # The oldest file is the one just written (e.g. its clock is behind): it stays all the same.
    removed = disk_cache.evict_least_recently_used(
        tmp_path, "ground_truth_*.npz", limit_bytes=250, keep=tmp_path / "ground_truth_1.npz"
    )
    assert [path.name for path in removed] == [f"ground_truth_{i}.npz" for i in (2, 3, 4)]
    assert sorted(path.name for path in tmp_path.iterdir()) == [
        ".ground_truth_6.npz.1.abc.tmp",
        "ground_truth_1.npz",
        "ground_truth_5.npz",
        "notes.txt",
    ]


def test_the_disk_cache_keeps_the_recently_read_scans_within_its_bound(tmp_path, monkeypatch, scene):
    finger, _ = scene
    monkeypatch.setattr(gt, "compute_ground_truth", _fake_scan)

    def path_of(name):
        return tmp_path / f"ground_truth_{_key(name, finger, FAKE_SPACING_M)}.npz"

    for i, name in enumerate(("a", "b", "c")):
        gt.ground_truth(finger, name, spacing_m=FAKE_SPACING_M, cache_dir=tmp_path)
        os.utime(path_of(name), (1000 * (i + 1), 1000 * (i + 1)))
    file_bytes = path_of("a").stat().st_size
    monkeypatch.setenv("TACTILE_ENV_CACHE_MAX_BYTES", str(int(3.5 * file_bytes)))
    _load_without_warnings(finger, "a", FAKE_SPACING_M, tmp_path)  # a read from disk counts as a use
    assert path_of("a").stat().st_mtime > 3000
    gt.ground_truth(finger, "d", spacing_m=FAKE_SPACING_M, cache_dir=tmp_path)
    assert sorted(tmp_path.iterdir()) == sorted(path_of(name) for name in "acd")
    # A bound below one scan keeps the scan just written, and only it.
    gt.ground_truth(finger, "e", spacing_m=FAKE_SPACING_M, cache_dir=tmp_path, cache_max_bytes=0)
    assert list(tmp_path.iterdir()) == [path_of("e")]


def test_the_cache_bound_defaults_to_1_gb_and_is_set_by_the_environment(monkeypatch):
    monkeypatch.delenv("TACTILE_ENV_CACHE_MAX_BYTES", raising=False)
    assert disk_cache.max_bytes() == 1_000_000_000
    monkeypatch.setenv("TACTILE_ENV_CACHE_MAX_BYTES", " 5000 ")
    assert disk_cache.max_bytes() == 5000
    assert disk_cache.max_bytes(7) == 7  # an argument wins over the environment


@pytest.mark.parametrize("setting", ["1 GB", "-1", "1.5", ""])
def test_a_bad_cache_bound_in_the_environment_is_refused_before_any_scan(tmp_path, monkeypatch, scene, setting):
    finger, _ = scene
    monkeypatch.setenv("TACTILE_ENV_CACHE_MAX_BYTES", setting)

    def no_scan(finger, spacing_m, contact_report="surface"):
        raise AssertionError("scanned despite a bad setting")

    monkeypatch.setattr(gt, "compute_ground_truth", no_scan)
    with pytest.raises(ValueError, match="TACTILE_ENV_CACHE_MAX_BYTES must be a non-negative whole number"):
        gt.ground_truth(finger, "ramp", spacing_m=FAKE_SPACING_M, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="TACTILE_ENV_CACHE_MAX_BYTES"):
        gt.cache_info(tmp_path)


@pytest.mark.parametrize("value", [-1, 1.5, True, "9"])
def test_a_bad_cache_bound_argument_is_refused(value):
    with pytest.raises(ValueError, match=r"cache size limit \[bytes\] must be an integer >= 0"):
        disk_cache.max_bytes(value)


def test_cache_info_and_clear_cache(tmp_path, monkeypatch, scene):
    finger, _ = scene
    monkeypatch.delenv("TACTILE_ENV_CACHE_MAX_BYTES", raising=False)
    missing = tmp_path / "not there"
    assert gt.cache_info(missing) == {"cache_dir": missing, "n_files": 0, "total_bytes": 0, "max_bytes": 10**9}
    assert gt.clear_cache(missing) == 0
    scans = []
    monkeypatch.setattr(gt, "compute_ground_truth", lambda *args: scans.append(args) or _fake_scan(*args))
    for name in ("a", "b"):
        gt.ground_truth(finger, name, spacing_m=FAKE_SPACING_M, cache_dir=tmp_path)
    _write(tmp_path / "notes.txt", 10, mtime_s=1)
    monkeypatch.setenv("TACTILE_ENV_CACHE_MAX_BYTES", "123456")
    total_bytes = sum(path.stat().st_size for path in tmp_path.glob("ground_truth_*.npz"))
    assert gt.cache_info(tmp_path) == {
        "cache_dir": tmp_path,
        "n_files": 2,
        "total_bytes": total_bytes,
        "max_bytes": 123456,
    }
    assert gt.clear_cache(tmp_path) == 2
    assert sorted(path.name for path in tmp_path.iterdir()) == ["notes.txt"]
    assert gt.cache_info(tmp_path)["n_files"] == 0
    # The memory cache is emptied too: the next request scans again.
    gt.ground_truth(finger, "a", spacing_m=FAKE_SPACING_M, cache_dir=tmp_path)
    assert len(scans) == 3


def test_the_memory_cache_drops_the_least_recently_used_scan(tmp_path, monkeypatch, scene):
    finger, _ = scene
    monkeypatch.setattr(gt, "compute_ground_truth", _fake_scan)
    monkeypatch.setattr(gt, "_MEMORY_CACHE", BoundedCache(3))
    for name in ("a", "b", "c", "a", "d"):
        gt.ground_truth(finger, name, spacing_m=FAKE_SPACING_M, cache_dir=tmp_path)
    assert gt._MEMORY_CACHE.keys() == [_key(name, finger, FAKE_SPACING_M) for name in ("c", "a", "d")]


def test_default_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("TACTILE_ENV_CACHE_DIR", str(tmp_path))
    assert gt.default_cache_dir() == tmp_path
    monkeypatch.delenv("TACTILE_ENV_CACHE_DIR")
    assert gt.default_cache_dir() == Path.home() / ".cache" / "tactile_env"


def test_the_scan_is_reported_the_way_the_episode_is(scene):
    """contact_report="fingertip": the scan's contacts are the fingertip positions, and the key differs."""
    finger, _ = scene
    surface = gt.compute_ground_truth(finger, REAL_SPACING_M, "surface")
    fingertip = gt.compute_ground_truth(finger, REAL_SPACING_M, "fingertip")
    nodes = scan_grid_xy_m(finger.workspace, REAL_SPACING_M)
    np.testing.assert_allclose(fingertip.grid_contacts_m[:, :2], nodes, atol=1e-12)
    assert not np.allclose(surface.grid_contacts_m[:, :2], nodes, atol=1e-4)  # beside walls the two differ
    keys = {_key("k", finger, REAL_SPACING_M, report) for report in ("surface", "fingertip")}
    assert len(keys) == 2
    with pytest.raises(ValueError, match="contact_report must be one of"):
        gt.ground_truth(finger, "k", REAL_SPACING_M, contact_report="kinematics")


SCAN_CASES = [
    ("block", {}),
    ("random", {"random_pose": True, "pose_offset_m": 0.005, "contact_report": "fingertip"}),
    ("random-test", {"scan_method": "height_field"}),
]


@pytest.mark.parametrize(("object_spec", "kwargs"), SCAN_CASES)
def test_scan_object_spec_is_the_truth_of_the_env_reset_with_that_seed(tmp_path, monkeypatch, object_spec, kwargs):
    kwargs = {**kwargs, "ground_truth_spacing_m": FAKE_SPACING_M}
    env = TactileExploreEnv(object=object_spec, max_contacts=1, contact_noise_m=0.001, **kwargs)
    env.reset(seed=3)
    expected = env.truth
    env.close()
    # A fresh cache: the function scans by itself, in a simulation of its own.
    monkeypatch.setenv("TACTILE_ENV_CACHE_DIR", str(tmp_path))
    gt._MEMORY_CACHE.clear()
    _assert_same(gt.scan_object_spec(object_spec, seed=3, **kwargs), expected)
    assert len(list(tmp_path.glob("ground_truth_*.npz"))) == 1
    assert set(kwargs) <= set(gt.SCAN_KWARGS)


def _no_simulation(*args, **kwargs):
    raise AssertionError("a simulation was built")


def test_scan_object_spec_builds_no_simulation_when_the_scan_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("TACTILE_ENV_CACHE_DIR", str(tmp_path))
    scanned = gt.scan_object_spec("arch", ground_truth_spacing_m=FAKE_SPACING_M)
    monkeypatch.setattr(gt.Simulation, "for_workspace", _no_simulation)
    _assert_same(gt.scan_object_spec("arch", ground_truth_spacing_m=FAKE_SPACING_M), scanned)  # from memory
    gt._MEMORY_CACHE.clear()
    _assert_same(gt.scan_object_spec("arch", ground_truth_spacing_m=FAKE_SPACING_M), scanned)  # from disk


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"contact_report": "kinematics"}, ValueError, "contact_report must be one of"),
        ({"ground_truth_spacing_m": 0.5}, ValueError, r"ground_truth_spacing_m must lie in \[0.0005, 0.02\] m"),
        ({"workspace": (0.13, 0.1, 0.06)}, TypeError, "workspace must be a tactile_env.Workspace"),
        ({"fit_mesh": False}, ValueError, "mesh files only"),
        ({"seed": -1}, ValueError, "seed"),
        ({"scan_method": "rays"}, ValueError, "scan_method must be one of"),
    ],
)
def test_scan_object_spec_refuses_what_the_env_refuses(monkeypatch, kwargs, error, match):
    monkeypatch.setattr(gt.Simulation, "for_workspace", _no_simulation)
    with pytest.raises(error, match=match):
        gt.scan_object_spec("random", **kwargs)


def test_a_height_field_scan_needs_the_mesh_and_builds_no_simulation(scene, tmp_path, monkeypatch):
    finger, mesh = scene
    with pytest.raises(ValueError, match="pass mesh="):
        gt.ground_truth(finger, mesh.cache_key(), REAL_SPACING_M, cache_dir=tmp_path, scan_method="height_field")
    truth = gt.ground_truth(
        finger, mesh.cache_key(), REAL_SPACING_M, cache_dir=tmp_path, scan_method="height_field", mesh=mesh
    )
    taps = gt.ground_truth(finger, mesh.cache_key(), REAL_SPACING_M, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("ground_truth_*.npz"))) == 2  # two methods, two files
    assert np.abs(truth.grid_contacts_m - taps.grid_contacts_m).max() < 0.01  # the same block, scanned twice
    monkeypatch.setenv("TACTILE_ENV_CACHE_DIR", str(tmp_path / "fresh"))
    monkeypatch.setattr(gt.Simulation, "for_workspace", _no_simulation)
    fresh = gt.scan_object_spec("block", ground_truth_spacing_m=REAL_SPACING_M, scan_method="height_field")
    _assert_same(fresh, truth)
