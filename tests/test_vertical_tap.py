"""The vertical tap from the geometry (tactile_env.vertical_tap): the pad's surface, the exact first
touch, the press, and the height-field scan against the per-tap scan it stands in for."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from tactile_env import vertical_tap as vt
from tactile_env.env import TactileExploreEnv
from tactile_env.finger import Finger, FingerConfig
from tactile_env.objects import make_object
from tactile_env.objects.primitives import cosine_dome
from tactile_env.sim import Simulation
from tactile_env.surface_estimate import reconstruct_m
from tactile_env.workspace import Workspace, scan_grid_xy_m

WORKSPACE = Workspace()
FINGER = FingerConfig()
PAD = vt.PadSurface.of(FINGER)
BUILT_INS = ("arch", "sawtooth", "wave", "ridge", "block", "rounded_block")
TOLERANCE_M = 5e-5  # the 0.05 mm the height-field scan must keep to the per-tap one where both are defined


def _lower_facets():
    """The lower facets of the fingertip's convex hull, as planes z = -(n_x u + n_y v + d) / n_z."""
    hull = ConvexHull(FINGER.hull_vertices_m())
    return hull.equations[hull.equations[:, 2] < -1e-9]


def _hull_lower_height_m(offsets_m):
    facets = _lower_facets()
    z = -(offsets_m @ facets[:, :2].T + facets[:, 3]) / facets[:, 2]
    return z.max(axis=1)


def test_the_pad_surface_is_the_lower_surface_of_the_simulated_hull():
    w = np.random.default_rng(0).uniform(-1.0, 1.0, size=(5000, 2))
    offsets_m = w * np.asarray(FINGER.semi_axes_m)
    gauge = PAD.gauge(w[:, 0], w[:, 1])
    inside = gauge <= 1.0
    np.testing.assert_allclose(PAD.height_m(offsets_m[inside]), _hull_lower_height_m(offsets_m[inside]), atol=1e-12)
    # The footprint is the hull's shadow, and the polytope never dips below the smooth pad.
    shadow = ConvexHull(FINGER.hull_vertices_m()[:, :2])
    in_shadow = np.all(offsets_m @ shadow.equations[:, :2].T + shadow.equations[:, 2] <= 1e-12, axis=1)
    clear = np.abs(gauge - 1.0) > 1e-9
    np.testing.assert_array_equal(inside[clear], in_shadow[clear])
    smooth = FINGER.pad_height_m(offsets_m[inside, 0], offsets_m[inside, 1])
    assert np.all(PAD.height_m(offsets_m[inside]) >= smooth - 1e-15)


def _reference_touch_m(nodes_m, vertices_m, faces):
    """The first touch by brute force over every pair of features, with the hull's own facets.

    Every finger vertex on every triangle, every mesh vertex under the finger, every mesh edge
    across every edge of the hull's lower facets: a superset of the contacts a first touch can be.
    """
    facets = _lower_facets()
    hull_vertices = FINGER.hull_vertices_m()
    hull = ConvexHull(hull_vertices)
    lower = hull.simplices[hull.equations[:, 2] < -1e-9]
    finger_points = hull_vertices[np.unique(lower)]
    sides = np.concatenate([lower[:, [0, 1]], lower[:, [1, 2]], lower[:, [2, 0]]])
    finger_edges = np.unique(np.sort(sides, axis=1), axis=0)
    shadow = ConvexHull(hull_vertices[:, :2])

    def in_footprint(offsets_m):
        return np.all(offsets_m @ shadow.equations[:, :2].T + shadow.equations[:, 2] <= 1e-12, axis=-1)

    def finger_height_m(offsets_m):
        return (-(offsets_m @ facets[:, :2].T + facets[:, 3]) / facets[:, 2]).max(axis=-1)

    best = np.zeros(len(nodes_m))
    for triangle in faces:
        a, b, c = vertices_m[triangle]
        normal = np.cross(b - a, c - a)
        if abs(normal[2]) > 1e-9 * np.linalg.norm(normal):
            # Every finger vertex against the triangle's face.
            points = nodes_m[:, None, :] + finger_points[None, :, :2]
            d = [
                (q[0] - p[0]) * (points[..., 1] - p[1]) - (q[1] - p[1]) * (points[..., 0] - p[0])
                for p, q in ((a, b), (b, c), (c, a))
            ]
            inside = (np.minimum.reduce(d) >= -1e-15) | (np.maximum.reduce(d) <= 1e-15)
            z = a[2] - (normal[0] * (points[..., 0] - a[0]) + normal[1] * (points[..., 1] - a[1])) / normal[2]
            value = np.where(inside, z - finger_points[None, :, 2], -np.inf).max(axis=1)
            best = np.maximum(best, value)
        for p, q in ((a, b), (b, c), (c, a)):
            # The edge's ends (mesh vertices) under the finger.
            for vertex in (p, q):
                offset = vertex[:2] - nodes_m
                best = np.maximum(best, np.where(in_footprint(offset), vertex[2] - finger_height_m(offset), -np.inf))
            # The edge across every edge of the finger's lower facets.
            direction = q - p
            for i, j in finger_edges:
                f0, f1 = hull_vertices[i], hull_vertices[j]
                g = f1[:2] - f0[:2]
                denominator = direction[0] * g[1] - direction[1] * g[0]
                if abs(denominator) < 1e-18:
                    continue
                start = nodes_m + f0[:2] - p[:2]  # solve p + t d = n + f0 + s g
                t = (start[:, 0] * g[1] - start[:, 1] * g[0]) / denominator
                s = (start[:, 0] * direction[1] - start[:, 1] * direction[0]) / denominator
                hit = (t >= 0.0) & (t <= 1.0) & (s >= 0.0) & (s <= 1.0)
                value = p[2] + t * direction[2] - (f0[2] + s * (f1[2] - f0[2]))
                best = np.maximum(best, np.where(hit, value, -np.inf))
    return best


def _small_dome():
    vertices, faces = cosine_dome(0.018, 0.012, 0.02, n_rings=4, n_sectors=10)
    return vertices + np.array([0.06, 0.05, 0.0]), faces


@pytest.mark.parametrize("shape", ["block", "ridge", "sawtooth", "random-test:0", "random:6", "dome"])
def test_the_first_touch_is_exact(shape):
    if shape == "dome":
        vertices_m, faces = _small_dome()
    else:
        mesh = make_object(shape, WORKSPACE)
        vertices_m, faces = mesh.vertices_m, mesh.faces
    nodes = scan_grid_xy_m(WORKSPACE, 0.005)
    touch = vt.vertical_touch(nodes, vertices_m, faces, PAD)
    np.testing.assert_allclose(touch.height_m, _reference_touch_m(nodes, vertices_m, faces), rtol=0.0, atol=1e-12)
    # The touching point lies on the finger's lower surface.
    np.testing.assert_allclose(touch.finger_point_m[:, 2], PAD.height_m(touch.finger_point_m[:, :2]), atol=1e-12)


def test_surface_heights_are_what_pybullet_rays_hit():
    mesh = make_object("random:3", WORKSPACE)
    simulation = Simulation.for_workspace(WORKSPACE)
    try:
        simulation.set_object(mesh.vertices_m, mesh.faces)
        Finger(simulation, WORKSPACE, FINGER)
        points = scan_grid_xy_m(WORKSPACE, 0.001)
        rays = simulation.surface_heights(points, 0.12)
    finally:
        simulation.close()
    ours = vt.surface_heights_m(points, mesh.vertices_m, mesh.faces)
    # A ray exactly along a triangle's border may slip past it; the geometry counts the border in.
    agree = np.abs(ours - rays) <= 1e-6
    assert agree.mean() > 0.995
    assert np.all(ours[~agree] > rays[~agree])


def _per_tap_scan(spec, spacing_m):
    """The per-tap scan of ``spec``, with each tap's first-touch height and its number of contact points."""
    mesh = make_object(spec, WORKSPACE)
    simulation = Simulation.for_workspace(WORKSPACE)
    try:
        simulation.set_object(mesh.vertices_m, mesh.faces)
        finger = Finger(simulation, WORKSPACE, FINGER)
        finger.prepare_scene(mesh.cache_key())
        touches, counts = [], []
        first_touch, press = finger._first_touch_m, finger._press

        def recording_first_touch(xy):
            height, where = first_touch(xy)
            touches.append(height)
            return height, where

        def recording_press(xy, height, where):
            result = press(xy, height, where)
            counts.append(len(result[1]))
            return result

        finger._first_touch_m = recording_first_touch
        finger._press = recording_press
        nodes = scan_grid_xy_m(WORKSPACE, spacing_m)
        results = [finger.tap(node) for node in nodes]
    finally:
        simulation.close()
    return (
        mesh,
        nodes,
        {
            "surface": np.array([r.contact_m for r in results]),
            "fingertip": np.array([r.fingertip_m for r in results]),
            "touch_m": np.array(touches),
            "points": np.array(counts),
        },
    )


def _compare_with_per_tap(spec, spacing_m):
    mesh, nodes, taps = _per_tap_scan(spec, spacing_m)
    touch = vt.vertical_touch(nodes, mesh.vertices_m, mesh.faces, PAD)
    # Where both are defined: pybullet met one contact point, on a face or the table, and its search
    # stopped within its tolerance of the exact first touch (elsewhere its queries missed a contact).
    defined = (
        (taps["points"] == 1)
        & np.isin(touch.kind, [vt.TABLE, vt.FACE])
        & (np.abs(taps["touch_m"] - touch.height_m) <= 2.0 * FINGER.contact_tolerance_m)
    )
    assert defined.mean() > 0.5
    for report, within, largest_m in (("fingertip", 0.95, 7e-4), ("surface", 0.6, 8e-3)):
        fast, _ = vt.scan_contacts(nodes, mesh.vertices_m, mesh.faces, FINGER, report)
        difference = np.abs(fast - taps[report]).max(axis=1)
        assert difference[defined].max() <= TOLERANCE_M, (spec, report)
        # Elsewhere they differ, as the module docstring says; by this much at most.
        assert (difference <= TOLERANCE_M).mean() >= within, (spec, report)
        assert difference.max() <= largest_m, (spec, report)
        benchmark = reconstruct_m(WORKSPACE, fast) - reconstruct_m(WORKSPACE, taps[report])
        assert np.sqrt(np.mean(benchmark**2)) <= (5e-5 if report == "fingertip" else 4e-4), (spec, report)


@pytest.mark.parametrize("spec", [*BUILT_INS, "random:3", "random-test:2"])
def test_the_height_field_scan_is_the_per_tap_scan_where_both_are_defined(spec):
    _compare_with_per_tap(spec, 0.005)


@pytest.mark.slow
@pytest.mark.parametrize("spec", [*BUILT_INS, "random:0", "random:1", "random:2", "random-test:0", "random-test:1"])
def test_the_height_field_scan_is_the_per_tap_scan_where_both_are_defined_at_full_spacing(spec):
    _compare_with_per_tap(spec, 0.0025)


def test_the_press_of_a_tap_on_the_pad_centre_reads_the_threshold():
    """A tap at the pad's centre presses 1.02 x threshold / stiffness, which the rounded taxels accept."""
    press = vt.press_m(FINGER, np.zeros((1, 3)))
    assert press[0] == pytest.approx(1.02 * FINGER.force_threshold_n / FINGER.stiffness_n_m, rel=1e-12)
    rim = vt.press_m(FINGER, np.array([[FINGER.semi_axes_m[0], 0.0, FINGER.pad_sag_m]]))
    assert press[0] < rim[0] <= FINGER.max_press_m


def test_the_env_with_the_height_field_casts_no_rays(monkeypatch):
    def no_rays(*args, **kwargs):
        raise AssertionError("pybullet's rays were cast")

    monkeypatch.setattr(Simulation, "surface_heights", no_rays)
    env = TactileExploreEnv(object="random", scan_method="height_field", max_contacts=3, ground_truth_spacing_m=0.01)
    try:
        for seed in range(2):
            env.reset(seed=seed)
            for _ in range(3):
                _, reward, _, _, info = env.step(env.action_space.sample())
                assert np.isfinite(reward) and np.isfinite(info["rmse_mm"])
    finally:
        env.close()
    with pytest.raises(ValueError, match="scan_method must be one of"):
        TactileExploreEnv(scan_method="rays")
