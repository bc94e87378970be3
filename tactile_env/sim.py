"""The pybullet scene: the only module that imports pybullet.

One :class:`Simulation` owns one physics client (DIRECT, or GUI for ``render_mode="human"``)
and three bodies: the table (a static box whose top face is the plane z = 0), the object (a
static concave triangle mesh) and the fingertip (a kinematic convex body placed by pose).
The rest of the package asks it questions (distances, contacts, ray heights, images) and
never talks to pybullet itself, as panda-gym's ``PyBullet`` wrapper does.

Object meshes reach pybullet through OBJ files. pybullet keeps a process-wide cache of the
mesh files it has parsed, keyed by path, so a path that came back would be simulated as the
mesh first loaded under it. Two defences, each enough alone: every client turns that cache
off (``enableFileCaching=0``; the switch is global, so other pybullet clients of the process
lose the cache too), and no path is ever used twice in a process. The files live in one
folder per process, ``$TMPDIR/tactile_env_meshes_pid<pid>_*``, each deleted once pybullet has
read it; the folder goes on close and at exit, and a crashed process's folder is swept by
the first :class:`Simulation` of a later one.
"""

from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import itertools
import os
import re
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile_env.workspace import Workspace

_LIBC = ctypes.CDLL(None)


@contextmanager
def _quiet_output(*fds: int) -> Iterator[None]:
    """Send C-level output on the file descriptors ``fds`` to /dev/null, restoring them after.

    pybullet's C code writes to the descriptors themselves, past Python's ``sys.stdout`` and
    ``sys.stderr``: "pybullet build time: ..." on stderr at import, and more on stdout at every
    connection. A Python exception raised inside the block is printed after it, when the
    descriptors are back.

    Args:
        fds: the descriptors to silence (1: stdout, 2: stderr).
    """
    sys.stdout.flush()
    sys.stderr.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    saved = {fd: os.dup(fd) for fd in fds}
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        _LIBC.fflush(None)  # C's buffers may still hold the banner: flush them into /dev/null
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with _quiet_output(1, 2):
    import pybullet
    from pybullet_utils import bullet_client

RAY_BATCH_SIZE = 16_000  # pybullet returns at most 16383 hits per rayTestBatch call
TABLE_NAME = "table"
MESHES_PER_SERVER = 32  # object meshes one physics server loads before it is replaced (to free them)
OBJECT_NAME = "object"
SWEEP_MIN_AGE_S = 60.0  # a dead process's mesh folder is swept only once it is this old [s]
MESH_DIR_PREFIX = "tactile_env_meshes_pid"  # then "<pid>_<random>": the pid tells whether its owner runs
TABLE_MARGIN_M = 0.05  # the table reaches this far past the workspace, under every pose of the finger [m]

_MESH_FILE_NUMBERS = itertools.count(1)  # never reset: pybullet must never see a mesh path twice
_MESH_DIR_LOCK = threading.Lock()  # guards the two globals below and the folder's creation and removal
_mesh_dir: tuple[int, Path] | None = None  # (owner pid, folder): a forked child makes its own
_prepared_for_pid: int | None = None  # the process that swept and registered the exit cleanup


#: A point or box corner (x, y, z) [m] as plain floats.
_Vector3 = tuple[float, float, float]


def _floats3(values: Sequence[float] | np.ndarray) -> _Vector3:
    """(x, y, z) as plain floats."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


@dataclass(frozen=True)
class ContactPoint:
    """One closest-point pair between the fingertip and another body, world frame [m].

    ``distance_m`` is negative when the two penetrate.
    """

    body: str
    position_on_finger_m: tuple[float, float, float]
    position_on_body_m: tuple[float, float, float]
    distance_m: float


class Simulation:
    """A pybullet client holding the table, one object and the fingertip.

    Args:
        gui: open the pybullet GUI instead of a headless DIRECT client.
        visuals: give the object visual shapes (needed to render; off saves memory).
        table_half_extents_m: half sides (x, y) of the table top [m], centred at ``table_centre_xy_m``.
        table_centre_xy_m: (x, y) of the table centre [m].

    Raises:
        RuntimeError: ``gui`` is set but no display can be opened (pybullet would end the process).
    """

    def __init__(
        self,
        *,
        gui: bool = False,
        visuals: bool = True,
        table_half_extents_m: tuple[float, float] = (0.15, 0.15),
        table_centre_xy_m: tuple[float, float] = (0.065, 0.05),
    ) -> None:
        if gui and (problem := display_problem()) is not None:
            # pybullet's GUI calls exit() in C++ when it finds no display: refuse before that.
            raise RuntimeError(f"the pybullet GUI cannot open a window: {problem}; use gui=False (headless)")
        self._mode = pybullet.GUI if gui else pybullet.DIRECT
        self._visuals = visuals or gui
        self._table = (table_half_extents_m, table_centre_xy_m)
        self._bodies: dict[str, int] = {}
        self._markers: list[int] = []
        self._finger_mesh: tuple | None = None
        self._client: bullet_client.BulletClient | None = None
        self._meshes_loaded = 0
        # Bounding boxes [m], (low, high): the object's in the world, the finger's in its frame,
        # and where the finger is; they let a query skip a body that is surely out of reach.
        # Plain floats, since they are compared several times a tap, where numpy's overhead showed.
        self._object_box_m: tuple[_Vector3, _Vector3] | None = None
        self._finger_box_m: tuple[_Vector3, _Vector3] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._finger_position_m: _Vector3 = (0.0, 0.0, 0.0)
        _prepare_mesh_dirs_once()
        self._connect()

    @classmethod
    def for_workspace(cls, workspace: Workspace, *, gui: bool = False, visuals: bool = False) -> Simulation:
        """The scene of a workspace: a table centred under it, reaching ``TABLE_MARGIN_M`` past each side.

        Args:
            workspace: the workspace the finger explores.
            gui: open the pybullet GUI instead of a headless DIRECT client.
            visuals: give the object visual shapes (needed to render).
        """
        half_extents_m = (0.5 * workspace.size_x_m + TABLE_MARGIN_M, 0.5 * workspace.size_y_m + TABLE_MARGIN_M)
        centre_xy_m = (0.5 * workspace.size_x_m, 0.5 * workspace.size_y_m)
        return cls(gui=gui, visuals=visuals, table_half_extents_m=half_extents_m, table_centre_xy_m=centre_xy_m)

    def _connect(self) -> None:
        """A fresh physics server with the table (and the finger, if there was one)."""
        with _quiet_output(1):
            self._client = bullet_client.BulletClient(connection_mode=self._mode)
        # The file cache would outlive the meshes and alias any path seen before (module docstring).
        self._client.setPhysicsEngineParameter(enableFileCaching=0)
        self._client.setGravity(0.0, 0.0, -9.81)
        self._bodies.clear()
        self._markers.clear()
        self._meshes_loaded = 0
        (half_x, half_y), (centre_x, centre_y) = self._table
        thickness_m = 0.01
        half_extents = [half_x, half_y, thickness_m]
        table_shape = self._client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half_extents)
        table_visual = self._client.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=half_extents, rgbaColor=[0.85, 0.82, 0.75, 1.0]
        )
        self._bodies[TABLE_NAME] = self._client.createMultiBody(
            0.0, table_shape, table_visual, basePosition=[centre_x, centre_y, -thickness_m]
        )
        if self._finger_mesh is not None:
            self.set_finger(*self._finger_mesh)

    @property
    def client_id(self) -> int:
        """pybullet's id of this client (for checks that it is disconnected after close)."""
        return self._connected()._client

    def _connected(self) -> bullet_client.BulletClient:
        if self._client is None:
            raise RuntimeError("the simulation is closed")
        return self._client

    def set_object(
        self, vertices_m: np.ndarray, faces: np.ndarray, rgba: Sequence[float] = (0.72, 0.52, 0.32, 1.0)
    ) -> None:
        """Replace the object by a static concave triangle mesh.

        Args:
            vertices_m: the vertices (n, 3) [m].
            faces: the triangles (k, 3), vertex indices.
            rgba: its colour, red, green, blue and alpha in [0, 1].
        """
        client = self._connected()
        if OBJECT_NAME in self._bodies:
            client.removeBody(self._bodies.pop(OBJECT_NAME))
        if self._meshes_loaded >= MESHES_PER_SERVER:
            # pybullet frees a mesh shape only with its physics server (removeBody keeps it), so a
            # scene that changes object at every reset would grow without bound: start afresh.
            client.disconnect()
            self._connect()
            client = self._connected()
        self._meshes_loaded += 1
        # The mesh goes through an OBJ file: pybullet keeps references to the Python lists that
        # createCollisionShape(vertices=...) is given, which would leak them at every object.
        with _MESH_DIR_LOCK:
            path = _process_mesh_dir() / f"object_{next(_MESH_FILE_NUMBERS)}.obj"
            _write_obj(path, np.asarray(vertices_m, dtype=float), np.asarray(faces, dtype=np.int64))
        try:
            collision = client.createCollisionShape(
                pybullet.GEOM_MESH, fileName=str(path), flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH
            )
            visual = -1
            if self._visuals:
                visual = client.createVisualShape(pybullet.GEOM_MESH, fileName=str(path), rgbaColor=list(rgba))
            if collision < 0:
                raise ValueError("pybullet could not build a collision shape from the object mesh")
            self._bodies[OBJECT_NAME] = client.createMultiBody(0.0, collision, visual, basePosition=[0.0, 0.0, 0.0])
        finally:
            path.unlink()  # pybullet has read it (with no file cache, it never reads it again)
        # Bullet pads shapes by a 1 mm margin by default; contacts must lie on the true surface.
        client.changeDynamics(self._bodies[OBJECT_NAME], -1, collisionMargin=0.0)
        vertices = np.asarray(vertices_m, dtype=float)
        self._object_box_m = (_floats3(vertices.min(axis=0)), _floats3(vertices.max(axis=0)))

    def set_finger(
        self, hull_vertices_m: np.ndarray, hull_faces: np.ndarray, rgba: Sequence[float] = (0.25, 0.25, 0.3, 1.0)
    ) -> None:
        """Create the fingertip as the convex hull of ``hull_vertices_m``.

        Args:
            hull_vertices_m: the vertices (n, 3) in the fingertip's own frame [m].
            hull_faces: the triangles (k, 3) of that hull, for drawing.
            rgba: its colour, red, green, blue and alpha in [0, 1].
        """
        client = self._connected()
        self._finger_mesh = (hull_vertices_m, hull_faces, rgba)
        vertices = np.asarray(hull_vertices_m, dtype=float).tolist()
        collision = client.createCollisionShape(pybullet.GEOM_MESH, vertices=vertices)
        visual = client.createVisualShape(
            pybullet.GEOM_MESH, vertices=vertices, indices=np.asarray(hull_faces).ravel().tolist(), rgbaColor=list(rgba)
        )
        self._bodies["finger"] = client.createMultiBody(0.0, collision, visual, basePosition=[0.0, 0.0, 1.0])
        hull = np.asarray(hull_vertices_m, dtype=float)
        self._finger_box_m = (_floats3(hull.min(axis=0)), _floats3(hull.max(axis=0)))
        self._finger_position_m = (0.0, 0.0, 1.0)
        client.changeDynamics(self._bodies["finger"], -1, collisionMargin=0.0)

    def place_finger(self, position_m: np.ndarray) -> None:
        """Put the fingertip frame's origin at ``position_m`` (3,) [m], upright."""
        position = _floats3(position_m)
        pybullet.resetBasePositionAndOrientation(
            self._bodies["finger"], position, [0, 0, 0, 1], physicsClientId=self.client_id
        )
        self._finger_position_m = position

    def _bodies_in_reach(self, max_distance_m: float) -> list[tuple[str, int]]:
        """The object and the table, each unless it is surely farther than ``max_distance_m`` from the finger.

        Surely: by a tenth of a millimetre, between bounding boxes, so that pybullet would find
        no pair within ``max_distance_m`` either; skipping it saves its query.
        """
        reach_m = max_distance_m + 1e-4
        position_m, (finger_low_m, finger_high_m) = self._finger_position_m, self._finger_box_m
        low_m = [p + b for p, b in zip(position_m, finger_low_m, strict=True)]
        high_m = [p + b for p, b in zip(position_m, finger_high_m, strict=True)]
        bodies = []
        if OBJECT_NAME in self._bodies and self._object_box_m is not None:
            object_low_m, object_high_m = self._object_box_m
            if all(a <= b + reach_m for a, b in zip(low_m, object_high_m, strict=True)) and all(
                a <= b + reach_m for a, b in zip(object_low_m, high_m, strict=True)
            ):
                bodies.append((OBJECT_NAME, self._bodies[OBJECT_NAME]))
        if low_m[2] <= reach_m:  # the table's top is the plane z = 0, under the finger
            bodies.append((TABLE_NAME, self._bodies[TABLE_NAME]))
        return bodies

    def closest_points(self, max_distance_m: float) -> list[ContactPoint]:
        """Closest-point pairs between the fingertip and the object and table within ``max_distance_m``."""
        client_id = self.client_id
        finger = self._bodies["finger"]
        points: list[ContactPoint] = []
        for name, body in self._bodies_in_reach(max_distance_m):
            for row in pybullet.getClosestPoints(finger, body, max_distance_m, physicsClientId=client_id):
                points.append(
                    ContactPoint(body=name, position_on_finger_m=row[5], position_on_body_m=row[6], distance_m=row[8])
                )
        return points

    def nearest_point(self, max_distance_m: float) -> tuple[float, np.ndarray | None]:
        """Smallest signed distance [m] from the fingertip to the object or table, and where on the fingertip.

        Returns ``(max_distance_m, None)`` when nothing is closer than ``max_distance_m``.
        """
        client_id = self.client_id
        finger = self._bodies["finger"]
        smallest, where = max_distance_m, None
        for _, body in self._bodies_in_reach(max_distance_m):
            for row in pybullet.getClosestPoints(finger, body, max_distance_m, physicsClientId=client_id):
                if row[8] < smallest:
                    smallest, where = row[8], row[5]
        return smallest, None if where is None else np.array(where)

    def surface_heights(self, xy_m: np.ndarray, z_from_m: float) -> np.ndarray:
        """Height of the first surface (object or table) hit by vertical rays cast down.

        The fingertip is moved out of the way for the cast.

        Args:
            xy_m: where the rays are cast, (n, 2) [m].
            z_from_m: the height they start from [m].

        Returns:
            The heights, (n,) [m].
        """
        client = self._connected()
        self.place_finger(np.array([0.0, 0.0, 10.0]))
        xy_m = np.asarray(xy_m, dtype=float)
        heights = np.zeros(len(xy_m))
        for start in range(0, len(xy_m), RAY_BATCH_SIZE):
            chunk = xy_m[start : start + RAY_BATCH_SIZE]
            ray_from = np.column_stack([chunk, np.full(len(chunk), z_from_m)])
            ray_to = np.column_stack([chunk, np.full(len(chunk), -0.005)])
            results = client.rayTestBatch(ray_from.tolist(), ray_to.tolist())
            heights[start : start + len(chunk)] = [hit[3][2] if hit[0] >= 0 else 0.0 for hit in results]
        return heights

    def show_contacts(self, contacts_m: np.ndarray, on_object: np.ndarray) -> None:
        """Draw a small sphere at every contact not yet drawn (visual only, no collision).

        Args:
            contacts_m: all contacts so far, (n, 3) [m].
            on_object: whether each touched the object (red) or the table (blue), (n,).
        """
        client = self._connected()
        for k in range(len(self._markers), len(contacts_m)):
            colour = [0.9, 0.1, 0.1, 1.0] if on_object[k] else [0.1, 0.3, 0.9, 1.0]
            shape = client.createVisualShape(pybullet.GEOM_SPHERE, radius=0.0012, rgbaColor=colour)
            self._markers.append(client.createMultiBody(0.0, -1, shape, basePosition=list(map(float, contacts_m[k]))))

    def clear_contacts(self) -> None:
        """Remove the contact markers drawn by :meth:`show_contacts`."""
        client = self._connected()
        for marker in self._markers:
            client.removeBody(marker)
        self._markers.clear()

    def render(
        self,
        width_px: int,
        height_px: int,
        target_m: Sequence[float] | np.ndarray,
        distance_m: float,
        yaw_deg: float,
        pitch_deg: float,
    ) -> np.ndarray:
        """An image of the scene from TinyRenderer (works headless).

        Args:
            width_px: the image's width [px].
            height_px: its height [px].
            target_m: the point the camera looks at (x, y, z) [m].
            distance_m: the camera's distance from it [m].
            yaw_deg: the camera's yaw [deg].
            pitch_deg: its pitch [deg].

        Returns:
            The RGB image, (height_px, width_px, 3) uint8.
        """
        client = self._connected()
        view = client.computeViewMatrixFromYawPitchRoll(list(target_m), distance_m, yaw_deg, pitch_deg, 0.0, 2)
        projection = client.computeProjectionMatrixFOV(45.0, width_px / height_px, 0.01, 2.0)
        _, _, rgba, _, _ = client.getCameraImage(
            width_px, height_px, view, projection, renderer=pybullet.ER_TINY_RENDERER
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)[:, :, :3].copy()

    def close(self) -> None:
        """Disconnect the client and remove the process's mesh folder if empty; safe to call more than once."""
        if self._client is not None:
            if self._client.isConnected():
                self._client.disconnect()
            self._client = None
            _remove_process_mesh_dir(only_if_empty=True)


def display_problem() -> str | None:
    """Why the pybullet GUI could not open a window here, or None when it can (as far as can be told).

    On Linux and the other X11 systems the GUI needs an X display: ``DISPLAY`` must be set and,
    where libX11 is found, ``XOpenDisplay`` must succeed. macOS and Windows are not probed.
    """
    if sys.platform in ("darwin", "win32"):
        return None
    display = os.environ.get("DISPLAY")
    if not display:
        return "no X display (DISPLAY is not set)"
    library = ctypes.util.find_library("X11")
    if library is None:
        return None  # no libX11 to probe with: let pybullet try the display it was given
    x11 = ctypes.CDLL(library)
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = x11.XOpenDisplay(display.encode())
    if not handle:
        return f"cannot open the X display DISPLAY={display!r}"
    x11.XCloseDisplay(handle)
    return None


def _process_mesh_dir() -> Path:
    """This process's folder for mesh files, made at first use (the caller holds ``_MESH_DIR_LOCK``)."""
    global _mesh_dir
    pid = os.getpid()
    if _mesh_dir is None or _mesh_dir[0] != pid or not _mesh_dir[1].is_dir():
        _mesh_dir = (pid, Path(tempfile.mkdtemp(prefix=f"{MESH_DIR_PREFIX}{pid}_")))
    return _mesh_dir[1]


def _remove_process_mesh_dir(only_if_empty: bool = False) -> None:
    """Remove this process's mesh folder (left alone if ``only_if_empty`` and files are in it)."""
    global _mesh_dir
    with _MESH_DIR_LOCK:
        if _mesh_dir is None or _mesh_dir[0] != os.getpid():
            return  # none made yet, or a forked child looking at its parent's
        try:
            if only_if_empty:
                _mesh_dir[1].rmdir()
            else:
                shutil.rmtree(_mesh_dir[1])
        except FileNotFoundError:
            pass
        except OSError:
            return  # not empty: a mesh of another Simulation is being loaded
        _mesh_dir = None


def _prepare_mesh_dirs_once() -> None:
    """At the first Simulation of a process: sweep the mesh folders of dead processes, plan the exit cleanup."""
    global _prepared_for_pid
    with _MESH_DIR_LOCK:
        if _prepared_for_pid == os.getpid():
            return
        _prepared_for_pid = os.getpid()
    atexit.register(_remove_process_mesh_dir)
    if os.name != "posix":
        return  # os.kill(pid, 0) probes liveness only on POSIX (on Windows it sends CTRL_C_EVENT)
    pattern = re.compile(rf"{re.escape(MESH_DIR_PREFIX)}(\d+)_.+")
    for path in Path(tempfile.gettempdir()).glob(f"{MESH_DIR_PREFIX}*"):
        match = pattern.fullmatch(path.name)
        if match is None or _process_alive(int(match[1])):
            continue
        try:
            status = path.lstat()
            # a minute's age too: where /tmp is shared between pid namespaces (containers), a pid
            # that looks dead here may be alive there, and its folder in use
            ours = path.is_dir() and not path.is_symlink() and status.st_uid == os.getuid()
            ours = ours and time.time() - status.st_mtime > SWEEP_MIN_AGE_S
        except OSError:
            continue  # gone meanwhile, or unreadable
        if ours:
            shutil.rmtree(path, ignore_errors=True)  # another process may be sweeping it too


def _process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists; in doubt, True (its folder is then kept)."""
    if pid <= 0:
        return True  # not a pid this module writes; os.kill would address a process group
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # it exists under another user, or the number is no pid at all: leave it
    return True


def _write_obj(path: Path, vertices_m: np.ndarray, faces: np.ndarray) -> None:
    """A Wavefront OBJ file of a triangle mesh (vertices (n, 3) [m], faces (k, 3), 0-based)."""
    lines = [f"v {x:.10f} {y:.10f} {z:.10f}" for x, y, z in vertices_m]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
