"""The pybullet wrapper: every mesh simulated as itself, mesh folders cleaned up, no exit() without a display."""

import ctypes.util
import itertools
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pybullet
import pytest
import trimesh

from tactile_env import Workspace, sim
from tactile_env.finger import Finger, FingerConfig
from tactile_env.sim import MESH_DIR_PREFIX, MESHES_PER_SERVER, SWEEP_MIN_AGE_S, Simulation

CENTRE_XY_M = np.array([0.065, 0.05])
NO_SUCH_PID = 2**22 + 1  # above Linux's largest pid_max (PID_MAX_LIMIT = 2**22) and macOS's 99999


def _box(height_m):
    """A 30 x 20 mm box of ``height_m`` standing on the table at the workspace centre."""
    box = trimesh.creation.box(extents=[0.03, 0.02, height_m])
    box.apply_translation([*CENTRE_XY_M, 0.5 * height_m])
    return np.array(box.vertices), np.array(box.faces)


def _simulation(visuals=False):
    """A scene with the table and the fingertip (which ray casts move out of the way)."""
    simulation = Simulation(visuals=visuals)
    Finger(simulation, Workspace(), FingerConfig())
    return simulation


def _centre_height_m(simulation):
    return float(simulation.surface_heights(CENTRE_XY_M[None], 0.2)[0])


def _set_file_caching(enabled):
    """pybullet's mesh-file cache is one switch for the whole process: flip it through a client of our own."""
    client = pybullet.connect(pybullet.DIRECT)
    pybullet.setPhysicsEngineParameter(enableFileCaching=int(enabled), physicsClientId=client)
    pybullet.disconnect(physicsClientId=client)


@pytest.fixture
def file_caching_on():
    """pybullet's default: parsed mesh files cached by path; switched off again afterwards."""
    _set_file_caching(True)
    yield
    _set_file_caching(False)


def _assert_boxes_read_their_heights(heights_m) -> None:
    """Boxes of these heights [m], one after another into one simulation, each read at its centre."""
    simulation = _simulation()
    measured_m = []
    for height_m in heights_m:
        simulation.set_object(*_box(height_m))
        measured_m.append(_centre_height_m(simulation))
    simulation.close()
    np.testing.assert_allclose(measured_m, heights_m, atol=1e-9)


def test_a_reused_mesh_path_is_read_afresh_because_the_file_cache_is_off(file_caching_on, monkeypatch):
    # Only one defence here: every mesh goes to the same path, so only a disabled cache can save it.
    monkeypatch.setattr(sim, "_MESH_FILE_NUMBERS", itertools.repeat(1))
    _assert_boxes_read_their_heights([0.010, 0.025, 0.040])


def test_mesh_paths_are_never_reused_even_where_the_file_cache_is_on(file_caching_on, monkeypatch):
    # Only the other defence: the cache stays on (the client's request to turn it off is dropped),
    # and the meshes go on past a server replacement, where the numbering used to start again.
    monkeypatch.setattr(pybullet, "setPhysicsEngineParameter", lambda **kwargs: None)
    _assert_boxes_read_their_heights(0.005 + 0.001 * np.arange(MESHES_PER_SERVER + 3))


def test_more_than_two_servers_of_meshes_are_each_tapped_as_themselves():
    # Boxes of distinct heights, one after another into one scene: past MESHES_PER_SERVER the
    # physics server is replaced, and box 33 was once simulated as box 1 (pybullet's file cache).
    # A small workspace keeps each scene's ray grid cheap. (tests/test_env.py has the same
    # through the env's reset(options={"object": path}), among the slow tests.)
    workspace = Workspace(size_x_m=0.02, size_y_m=0.02)
    centre_xy_m = np.array([0.01, 0.01])
    simulation = Simulation(visuals=False, table_half_extents_m=(0.03, 0.03), table_centre_xy_m=tuple(centre_xy_m))
    finger = Finger(simulation, workspace, FingerConfig())
    heights_m = 0.005 + 0.0005 * np.arange(2 * MESHES_PER_SERVER + 1)
    tapped_m = []
    for height_m in heights_m:
        box = trimesh.creation.box(extents=[0.012, 0.012, height_m])
        box.apply_translation([*centre_xy_m, 0.5 * height_m])
        simulation.set_object(box.vertices, box.faces)
        finger.prepare_scene()
        result = finger.tap(centre_xy_m)
        assert result.on_object
        tapped_m.append(result.contact_m[2])
    simulation.close()
    np.testing.assert_allclose(tapped_m, heights_m, atol=1e-6)


def _own_mesh_dirs():
    return sorted(Path(tempfile.gettempdir()).glob(f"{MESH_DIR_PREFIX}{os.getpid()}_*"))


def test_mesh_files_are_deleted_once_loaded_and_the_folder_on_close():
    simulation = _simulation(visuals=True)
    simulation.set_object(*_box(0.02))
    folders = _own_mesh_dirs()
    assert len(folders) == 1 and list(folders[0].iterdir()) == []
    image = simulation.render(64, 64, (0.065, 0.05, 0.01), 0.22, 35.0, -45.0)
    assert image.std() > 5.0  # the object is still drawn: pybullet needs the file no more
    assert _centre_height_m(simulation) == pytest.approx(0.02, abs=1e-9)
    simulation.close()
    assert _own_mesh_dirs() == []


def _run_python(code, tmp_path, set_env=None, unset=()):
    """Run ``code`` in a fresh interpreter whose temp folder is ``tmp_path``."""
    environ = {k: v for k, v in os.environ.items() if k not in unset}
    environ.update(TMPDIR=str(tmp_path), **(set_env or {}))
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], env=environ, capture_output=True, text=True, timeout=120
    )


LOAD_A_MESH = """
    import json, os, trimesh
    from tactile_env.sim import Simulation
    simulation = Simulation(visuals=False)
    box = trimesh.creation.box(extents=[0.03, 0.02, 0.01])
    simulation.set_object(box.vertices, box.faces)
    print(json.dumps(os.listdir(os.environ["TMPDIR"])))
    if os.environ.get("CRASH"):
        os._exit(3)  # as a kill would: no close, no atexit
"""


def test_mesh_folders_of_dead_processes_are_swept_and_live_ones_kept(tmp_path):
    dead = tmp_path / f"{MESH_DIR_PREFIX}{NO_SUCH_PID}_abc"
    alive = tmp_path / f"{MESH_DIR_PREFIX}{os.getpid()}_abc"  # this test's process runs
    # A name of the former scheme (tactile_env_meshes_ + 8 random characters), which holds no
    # pid even where it looks like one: not ours to judge.
    foreign = tmp_path / "tactile_env_meshes_12345_ab"
    for folder in (dead, alive, foreign):
        folder.mkdir()
        (folder / "object_1.obj").write_text("v 0 0 0\n")

    crashed = _run_python(LOAD_A_MESH, tmp_path, set_env={"CRASH": "1"})
    assert crashed.returncode == 3, crashed.stderr
    left = [p for p in tmp_path.iterdir() if p not in (dead, alive, foreign)]
    assert len(left) == 1 and left[0].name.startswith(MESH_DIR_PREFIX)  # what the crash left behind
    # A dead pid's folder younger than SWEEP_MIN_AGE_S is kept (its pid may live in another namespace).
    young = tmp_path / f"{MESH_DIR_PREFIX}{NO_SUCH_PID}_young"
    young.mkdir()
    old_s = time.time() - SWEEP_MIN_AGE_S - 10.0
    for folder in (dead, alive, foreign, left[0]):
        os.utime(folder, (old_s, old_s))

    clean = _run_python(LOAD_A_MESH, tmp_path)
    assert clean.returncode == 0, clean.stderr
    # While the second process ran, the first one's folder and the dead pid's were gone.
    seen = json.loads(clean.stdout)
    assert dead.name not in seen and left[0].name not in seen
    assert alive.name in seen and foreign.name in seen and young.name in seen
    # And at its exit the second process removed its own folder.
    assert sorted(tmp_path.iterdir()) == sorted([alive, foreign, young])


def test_gui_without_a_display_raises_instead_of_exiting(monkeypatch):
    # (tests/test_env.py runs the env's case in a fresh interpreter, which must live on.)
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="DISPLAY is not set"):
        Simulation(gui=True)


@pytest.mark.skipif(ctypes.util.find_library("X11") is None, reason="needs libX11 to probe a display")
def test_gui_with_an_unreachable_display_raises(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":4093")  # no X server listens there
    with pytest.raises(RuntimeError, match="cannot open the X display"):
        Simulation(gui=True)
