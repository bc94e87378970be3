"""Tests of tactile_env.objects: built-in shapes, mesh files, URDF, procedural shapes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tactile_env.env import TactileExploreEnv
from tactile_env.objects import (
    MAX_MESH_FACES,
    MESH_SUFFIXES,
    OBJECT_NAMES,
    ObjectMesh,
    expand_object_specs,
    make_object,
)
from tactile_env.workspace import Workspace

WORKSPACE = Workspace()
CENTRE_XY = np.array([WORKSPACE.size_x_m, WORKSPACE.size_y_m]) / 2.0


def top_profile(obj: ObjectMesh) -> tuple[np.ndarray, np.ndarray]:
    """(x, z_top) [m] of an extruded built-in, read off the vertices of its side wall at max y."""
    vertices = obj.vertices_m
    side = vertices[np.isclose(vertices[:, 1], vertices[:, 1].max(), atol=1e-12)]
    xs = np.unique(side[:, 0])
    return xs, np.array([side[side[:, 0] == x, 2].max() for x in xs])


def interior_extrema(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the strict interior local maxima and minima of a sampled profile."""
    inner = np.arange(1, len(z) - 1)
    maxima = inner[(z[inner] > z[inner - 1]) & (z[inner] > z[inner + 1])]
    minima = inner[(z[inner] < z[inner - 1]) & (z[inner] < z[inner + 1])]
    return maxima, minima


def slope_jumps(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Changes of slope between consecutive profile segments."""
    return np.abs(np.diff(np.diff(z) / np.diff(x)))


def assert_rests_inside(obj: ObjectMesh, margin_m: float = 0.0, max_height_m: float = 0.050) -> None:
    low, high = obj.bounds_m
    assert low[2] == pytest.approx(0.0, abs=1e-9)
    assert np.all(low[:2] >= margin_m - 1e-9)
    assert np.all(high[:2] <= np.array([WORKSPACE.size_x_m, WORKSPACE.size_y_m]) - margin_m + 1e-9)
    assert 0.0 < obj.height_m <= max_height_m + 1e-12


# ---------------------------------------------------------------------------------------- built-ins


BUILTIN_FOOTPRINTS_MM = {
    "arch": (70.0, 50.0),
    "sawtooth": (70.0, 50.0),
    "wave": (70.0, 50.0),
    "ridge": (70.0, 50.0),
    "block": (66.0, 50.0),
    "rounded_block": (79.59, 50.0),
}


def test_every_builtin_has_a_documented_footprint() -> None:
    assert tuple(BUILTIN_FOOTPRINTS_MM) == OBJECT_NAMES


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_builtin_is_a_closed_outward_mesh_resting_inside_the_workspace(name: str) -> None:
    obj = make_object(name, WORKSPACE)
    mesh = obj.to_trimesh()
    assert obj.name == name
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0.0  # outward normals
    assert_rests_inside(obj, margin_m=0.020)
    footprint = obj.footprint_bounds_m
    assert np.allclose(footprint.mean(axis=0), CENTRE_XY, atol=1e-12)
    assert np.allclose(np.ptp(footprint, axis=0), np.array(BUILTIN_FOOTPRINTS_MM[name]) * 1e-3, atol=1e-5)


def test_arch_has_a_smooth_arched_top_on_a_base() -> None:
    x, z = top_profile(make_object("arch", WORKSPACE))
    assert z[0] == pytest.approx(0.020)
    assert z[-1] == pytest.approx(0.020)
    assert z.max() == pytest.approx(0.040, abs=1e-6)
    assert x[np.argmax(z)] == pytest.approx(CENTRE_XY[0], abs=1e-3)
    assert len(x) >= 100
    assert np.all(np.diff(z, 2) < 0.0)


def test_sawtooth_has_four_teeth_on_the_same_base() -> None:
    x, z = top_profile(make_object("sawtooth", WORKSPACE))
    maxima, minima = interior_extrema(z)
    assert len(maxima) >= 4
    assert np.allclose(z[maxima], 0.030)
    assert np.allclose(z[minima], 0.020)
    assert np.allclose(x[maxima] - x[0], [0.014, 0.0315, 0.049, 0.0665])
    assert z[0] == pytest.approx(0.020)


def test_wave_and_ridge_share_their_shape_but_only_the_ridge_is_sharp() -> None:
    x_wave, z_wave = top_profile(make_object("wave", WORKSPACE))
    x_ridge, z_ridge = top_profile(make_object("ridge", WORKSPACE))
    for x, z in ((x_wave, z_wave), (x_ridge, z_ridge)):
        maxima, minima = interior_extrema(z)
        assert len(maxima) == 1
        assert len(minima) == 1
        assert z[maxima[0]] == pytest.approx(0.035)
        assert z[minima[0]] == pytest.approx(0.015)
        assert x[maxima[0]] - x[0] == pytest.approx(0.0175, abs=1e-6)
        assert x[minima[0]] - x[0] == pytest.approx(0.0525, abs=1e-6)
    assert slope_jumps(x_wave, z_wave).max() < 0.1
    assert slope_jumps(x_ridge, z_ridge).min() > 1.0


def test_block_has_a_flat_top_and_straight_bottom_edges() -> None:
    obj = make_object("block", WORKSPACE)
    x, z = top_profile(obj)
    top = x[np.isclose(z, z.max())]
    assert z.max() == pytest.approx(0.030)
    assert np.ptp(top) == pytest.approx(0.030)
    assert z[0] == 0.0
    assert z[-1] == 0.0
    assert len(x) == 4  # flat faces only
    assert slope_jumps(x, z)[[0, -1]].min() > 1.0


def test_rounded_block_differs_from_block_only_near_the_bottom() -> None:
    x_block, z_block = top_profile(make_object("block", WORKSPACE))
    x_round, z_round = top_profile(make_object("rounded_block", WORKSPACE))
    upper = np.linspace(x_block[0], x_block[-1], 500)
    upper = upper[np.interp(upper, x_block, z_block) >= 0.006]
    assert np.allclose(np.interp(upper, x_round, z_round), np.interp(upper, x_block, z_block), atol=1e-9)
    assert x_round[0] < x_block[0] - 0.005
    assert x_round[-1] > x_block[-1] + 0.005
    assert np.interp(x_block[0], x_round, z_round) > 0.001
    first_slope = (z_round[1] - z_round[0]) / (x_round[1] - x_round[0])
    assert 0.0 < first_slope < 0.2  # tangent to the table: a concave curved edge


def test_builtin_that_does_not_fit_the_workspace_is_refused() -> None:
    with pytest.raises(ValueError, match="outside the workspace"):
        make_object("arch", Workspace(size_x_m=0.05))


# ---------------------------------------------------------------------------------------- names


def test_expand_object_specs() -> None:
    assert expand_object_specs("all") == list(OBJECT_NAMES)
    assert expand_object_specs("arch, wave") == ["arch", "wave"]
    assert expand_object_specs([" block ", "random:3"]) == ["block", "random:3"]
    assert expand_object_specs(["all"]) == list(OBJECT_NAMES)
    for empty in ("", " ", "arch,,wave", []):
        with pytest.raises(ValueError, match="empty object spec"):
            expand_object_specs(empty)


def test_object_spec_ranges_expand_to_fixed_shapes() -> None:
    assert expand_object_specs("random:2-4, random-test:0-1") == [
        "random:2", "random:3", "random:4", "random-test:0", "random-test:1"
    ]  # fmt: skip
    with pytest.raises(ValueError, match="empty shape range"):
        expand_object_specs("random:5-4")


def test_object_spec_families_refused_where_objects_must_be_fixed() -> None:
    assert expand_object_specs("random, arch") == ["random", "arch"]
    for family in ("random", "random-test"):
        with pytest.raises(ValueError, match=f"use {family}:SEED"):
            expand_object_specs(f"arch,{family}", allow_families=False)
    with pytest.raises(TypeError, match="sequence of strings"):
        expand_object_specs(3)


def test_unknown_object_message_lists_the_allowed_forms() -> None:
    with pytest.raises(ValueError, match="pyramid") as info:
        make_object("pyramid", WORKSPACE)
    for allowed in (*OBJECT_NAMES, *MESH_SUFFIXES, "random", "random-test:SEED"):
        assert allowed in str(info.value)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), float("inf")])
def test_invalid_scale_is_refused(scale: float) -> None:
    with pytest.raises(ValueError, match="scale"):
        make_object("arch", WORKSPACE, scale=scale)


@pytest.mark.parametrize("spec", [b"arch", 3, None])
def test_spec_that_is_not_a_string_or_path_is_refused(spec: object) -> None:
    with pytest.raises(TypeError, match="object spec must be a str"):
        make_object(spec, WORKSPACE)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------- ObjectMesh


def test_cache_key_follows_the_geometry_not_the_name() -> None:
    block = make_object("block", WORKSPACE)
    assert make_object("block", WORKSPACE).cache_key() == block.cache_key()
    assert ObjectMesh("other", block.vertices_m + 1e-13, block.faces).cache_key() == block.cache_key()
    assert ObjectMesh("block", block.vertices_m + 1e-6, block.faces).cache_key() != block.cache_key()
    assert make_object("rounded_block", WORKSPACE).cache_key() != block.cache_key()


def test_object_mesh_is_immutable_and_validated() -> None:
    block = make_object("block", WORKSPACE)
    with pytest.raises(ValueError, match="read-only"):
        block.vertices_m[0, 0] = 1.0
    with pytest.raises(ValueError, match="vertices_m"):
        ObjectMesh("bad", np.zeros((4, 2)), np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="faces"):
        ObjectMesh("bad", np.zeros((4, 3)), np.array([[0, 1, 4]]))


# ---------------------------------------------------------------------------------------- mesh files


def box_mm(transform: np.ndarray | None = None) -> trimesh.Trimesh:
    """A 40 x 10 x 25 box (file units: mm), its largest face 40 x 25."""
    box = trimesh.creation.box(extents=(40.0, 10.0, 25.0))
    if transform is not None:
        box.apply_transform(transform)
    return box


def tilted_box_file(tmp_path: Path, suffix: str) -> Path:
    transform = trimesh.transformations.euler_matrix(0.3, 1.1, -0.7)
    transform[:3, 3] = (500.0, -300.0, 200.0)
    path = tmp_path / f"box{suffix}"
    box_mm(transform).export(path)
    return path


@pytest.mark.parametrize("suffix", [".obj", ".STL"])
def test_mesh_file_is_fitted_onto_its_largest_face_and_centred(tmp_path: Path, suffix: str) -> None:
    path = tilted_box_file(tmp_path, suffix)
    obj = make_object(str(path), WORKSPACE)
    assert obj.name == str(path)
    assert obj.to_trimesh().is_watertight
    scale = 0.7 * WORKSPACE.size_x_m / 40.0  # x is the binding limit: 91 x 56.9 x 22.75 mm
    assert np.allclose(np.ptp(obj.vertices_m, axis=0), np.array([40.0, 25.0, 10.0]) * scale, rtol=1e-4)
    assert np.allclose(obj.footprint_bounds_m.mean(axis=0), CENTRE_XY, atol=1e-9)
    assert_rests_inside(obj)


def test_mesh_file_with_inward_faces_comes_out_with_outward_faces(tmp_path: Path) -> None:
    box = box_mm()
    box.invert()
    box.export(tmp_path / "inward.obj")
    assert trimesh.load(tmp_path / "inward.obj", force="mesh").volume < 0.0
    assert make_object(tmp_path / "inward.obj", WORKSPACE).to_trimesh().volume > 0.0


def test_mesh_file_scale_replaces_the_automatic_one(tmp_path: Path) -> None:
    path = tilted_box_file(tmp_path, ".obj")
    obj = make_object(path, WORKSPACE, scale=0.001)
    assert np.allclose(np.ptp(obj.vertices_m, axis=0), [0.040, 0.025, 0.010], atol=1e-7)
    assert np.allclose(obj.footprint_bounds_m.mean(axis=0), CENTRE_XY, atol=1e-9)
    assert obj.bounds_m[0, 2] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="smaller scale"):
        make_object(path, WORKSPACE, scale=0.01)


def test_mesh_file_without_fit_is_taken_as_metres(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(0.04, 0.03, 0.02))
    box.apply_translation((0.05, 0.04, 0.01))
    path = tmp_path / "inside.obj"
    box.export(path)
    obj = make_object(path, WORKSPACE, fit=False)
    assert np.allclose(np.unique(obj.vertices_m, axis=0), np.unique(box.vertices, axis=0), atol=1e-7)
    for shift, name in (((0.1, 0.0, 0.0), "outside.obj"), ((0.0, 0.0, 0.005), "floating.obj")):
        moved = box.copy()
        moved.apply_translation(shift)
        moved.export(tmp_path / name)
        with pytest.raises(ValueError, match="fit=True"):
            make_object(tmp_path / name, WORKSPACE, fit=False)


def test_flat_mesh_file_cannot_be_fitted(tmp_path: Path) -> None:
    square = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    square.export(tmp_path / "square.obj")
    with pytest.raises(ValueError, match="flat"):
        make_object(tmp_path / "square.obj", WORKSPACE)


def box_file_with_vertex(tmp_path: Path, suffix: str, value: float) -> Path:
    """The mm box as a mesh file whose first vertex has ``value`` for its x coordinate."""
    box = box_mm()
    vertices = np.array(box.vertices)
    vertices[0, 0] = value
    path = tmp_path / f"box{suffix}"
    trimesh.Trimesh(vertices, box.faces, process=False).export(path)
    return path


@pytest.mark.parametrize(("suffix", "value"), [(".obj", float("nan")), (".obj", float("inf")), (".stl", float("nan"))])
def test_mesh_file_with_a_non_finite_vertex_is_refused(tmp_path: Path, suffix: str, value: float) -> None:
    path = box_file_with_vertex(tmp_path, suffix, value)
    assert len(trimesh.load(path, force="mesh").faces) < 12  # trimesh alone drops the vertex and its faces
    with pytest.raises(ValueError, match=re.escape(str(path)) + ".*non-finite"):
        make_object(path, WORKSPACE)


def test_subdivided_box_rests_on_its_largest_face(tmp_path: Path) -> None:
    # Each face split into 16 triangles: the centre of mass projects onto triangle edges, where
    # triangles tip onto each other (trimesh's compute_stable_poses stood this box on an end).
    vertices, faces = box_mm().vertices, box_mm().faces
    for _ in range(2):
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    transform = trimesh.transformations.euler_matrix(0.3, 1.1, -0.7)
    transform[:3, 3] = (500.0, -300.0, 200.0)
    box = trimesh.Trimesh(vertices, faces)
    box.apply_transform(transform)
    box.export(tmp_path / "subdivided.obj")
    obj = make_object(tmp_path / "subdivided.obj", WORKSPACE)
    scale = 0.7 * WORKSPACE.size_x_m / 40.0
    assert np.allclose(np.ptp(obj.vertices_m, axis=0), np.array([40.0, 25.0, 10.0]) * scale, rtol=1e-6)


def test_filleted_block_with_split_faces_rests_on_its_largest_face(tmp_path: Path) -> None:
    # A 40 x 10 x 25 block with 2 mm rounded edges, its faces split to at most 8 mm: thin hull
    # triangles made trimesh's compute_stable_poses probabilities NaN and stand it on an end.
    corners = np.array(np.meshgrid([-18.0, 18.0], [-3.0, 3.0], [-10.5, 10.5])).T.reshape(-1, 3)
    ball = trimesh.creation.icosphere(subdivisions=1, radius=2.0)
    block = trimesh.convex.convex_hull(np.concatenate([ball.vertices + corner for corner in corners]))
    block = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(block.vertices, block.faces, max_edge=8.0))
    transform = trimesh.transformations.euler_matrix(0.3, 1.1, -0.7)
    transform[:3, 3] = (500.0, -300.0, 200.0)
    block.apply_transform(transform)
    block.export(tmp_path / "filleted.obj")
    obj = make_object(tmp_path / "filleted.obj", WORKSPACE)
    extents_mm = np.ptp(block.vertices @ transform[:3, :3], axis=0)  # back in the block's own axes
    scale = 0.7 * WORKSPACE.size_x_m / extents_mm[0]
    assert np.allclose(np.ptp(obj.vertices_m, axis=0), extents_mm[[0, 2, 1]] * scale, rtol=1e-6)


def convex_solids() -> list[trimesh.Trimesh]:
    """Boxes, cylinders and random convex polytopes of assorted proportions, seeded."""
    rng = np.random.default_rng(7)
    solids = [trimesh.creation.box(extents=rng.uniform(5.0, 50.0, 3)) for _ in range(4)]
    solids += [
        trimesh.creation.cylinder(radius=rng.uniform(5.0, 30.0), height=rng.uniform(5.0, 60.0), sections=n)
        for n in (6, 16, 40)
    ]
    solids += [trimesh.convex.convex_hull(rng.normal(size=(30, 3)) * rng.uniform(5.0, 30.0, 3)) for _ in range(5)]
    for solid in solids:
        transform = trimesh.transformations.random_rotation_matrix(rng.random(3))
        transform[:3, 3] = rng.uniform(-100.0, 100.0, 3)
        solid.apply_transform(transform)
    return solids


@pytest.mark.parametrize("index", range(12))
def test_fitted_pose_is_trimesh_most_probable_stable_pose(tmp_path: Path, index: int) -> None:
    # trimesh's compute_stable_poses, an independent implementation, is right on these clean solids.
    solid = convex_solids()[index]
    solid.export(tmp_path / "solid.obj")
    loaded = trimesh.load(tmp_path / "solid.obj", force="mesh")
    transforms, probabilities = loaded.compute_stable_poses(center_mass=loaded.center_mass)
    rested = trimesh.transform_points(loaded.vertices, transforms[int(np.argmax(probabilities))])
    obj = make_object(tmp_path / "solid.obj", WORKSPACE)
    scale = obj.height_m / np.ptp(rested[:, 2])
    _, footprint = trimesh.bounds.oriented_bounds_2D(rested[:, :2])
    assert np.allclose(np.ptp(obj.vertices_m[:, :2], axis=0), np.sort(footprint)[::-1] * scale, rtol=1e-9)


@pytest.fixture(scope="module")
def sphere_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A unit icosphere of 81,920 faces, many more than MAX_MESH_FACES."""
    path = tmp_path_factory.mktemp("sphere") / "sphere.obj"
    trimesh.creation.icosphere(subdivisions=6, radius=1.0).export(path)
    return path


def assert_on_sphere(obj: ObjectMesh, centre_m: np.ndarray, radius_m: float, tolerance_m: float) -> None:
    distances_m = np.linalg.norm(obj.vertices_m - centre_m, axis=1)
    assert np.all(np.abs(distances_m - radius_m) < tolerance_m)
    assert obj.to_trimesh().volume == pytest.approx(4.0 / 3.0 * np.pi * radius_m**3, rel=0.005)


def test_large_mesh_file_is_simplified_where_it_lies(tmp_path: Path) -> None:
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=0.02)
    sphere.apply_translation((0.065, 0.05, 0.02))
    sphere.export(tmp_path / "resting.obj")
    obj = make_object(tmp_path / "resting.obj", WORKSPACE, fit=False)
    assert MAX_MESH_FACES // 2 < len(obj.faces) <= MAX_MESH_FACES
    assert obj.bounds_m[0, 2] == pytest.approx(0.0, abs=1e-12)  # it still rests on the table
    assert_on_sphere(obj, np.array([0.065, 0.05, 0.02]), 0.02, tolerance_m=2e-5)


def test_large_mesh_file_is_simplified_and_fitted(sphere_file: Path) -> None:
    obj = make_object(sphere_file, WORKSPACE)
    assert MAX_MESH_FACES // 2 < len(obj.faces) <= MAX_MESH_FACES
    diameter_m = 0.83 * WORKSPACE.height_m  # the height limit binds: 49.8 mm
    assert obj.height_m == pytest.approx(diameter_m, abs=1e-9)
    assert np.allclose(np.ptp(obj.footprint_bounds_m, axis=0), diameter_m, atol=5e-5)
    assert np.allclose(obj.footprint_bounds_m.mean(axis=0), CENTRE_XY, atol=1e-9)
    centre_m = np.append(CENTRE_XY, diameter_m / 2.0)
    assert_on_sphere(obj, centre_m, diameter_m / 2.0, tolerance_m=5e-5)


def test_large_mesh_file_keeps_its_flat_faces_and_sharp_corners(tmp_path: Path) -> None:
    vertices, faces = box_mm().vertices, box_mm().faces
    for _ in range(6):
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    box = trimesh.Trimesh(vertices, faces)
    box.apply_transform(trimesh.transformations.euler_matrix(0.3, 1.1, -0.7))
    box.export(tmp_path / "dense_box.obj")
    assert len(box.faces) > 2 * MAX_MESH_FACES
    obj = make_object(tmp_path / "dense_box.obj", WORKSPACE)
    assert len(obj.faces) <= MAX_MESH_FACES
    scale = 0.7 * WORKSPACE.size_x_m / 40.0
    assert np.allclose(np.ptp(obj.vertices_m, axis=0), np.array([40.0, 25.0, 10.0]) * scale, rtol=1e-6)
    # Every vertex stays on a face of the box; only triangles across an edge cut a little off it.
    low, high = obj.bounds_m
    to_faces_m = np.minimum(np.abs(obj.vertices_m - low), np.abs(obj.vertices_m - high)).min(axis=1)
    assert to_faces_m.max() < 1e-9
    assert obj.to_trimesh().volume == pytest.approx(40.0 * 25.0 * 10.0 * scale**3, rel=1e-3)


def test_large_mesh_file_is_simulated_as_fitted_and_tapped_on_its_surface(sphere_file: Path) -> None:
    env = TactileExploreEnv(object=str(sphere_file), max_contacts=4, ground_truth_spacing_m=0.01)
    env.reset(seed=0)
    obj = make_object(sphere_file, WORKSPACE)
    assert env.mesh.cache_key() == obj.cache_key()  # the scan and the episode tap this very mesh
    radius_m = obj.height_m / 2.0
    for xy_m in ([0.065, 0.05], [0.075, 0.05], [0.065, 0.035], [0.08, 0.062]):
        *_, info = env.step(env.xy_m_to_action(np.array(xy_m)))
        assert info["on_object"]
        distance_m = np.linalg.norm(info["contact"] - np.append(CENTRE_XY, radius_m))
        assert distance_m == pytest.approx(radius_m, abs=1e-4)
    env.close()


@pytest.mark.parametrize("name", ["missing.obj", "missing.stl", "missing.urdf"])
def test_missing_mesh_file_is_named(tmp_path: Path, name: str) -> None:
    with pytest.raises(FileNotFoundError, match=re.escape(name)):
        make_object(tmp_path / name, WORKSPACE)


@pytest.mark.parametrize("name", ["broken.obj", "broken.stl", "broken.urdf"])
def test_broken_mesh_file_is_named(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_text("this is not a mesh\n<<< 1 2 ?\n")
    with pytest.raises(ValueError, match=re.escape(name)):
        make_object(path, WORKSPACE)


# ---------------------------------------------------------------------------------------- URDF

URDF = """<robot name="thing">
  <link name="base">
    <visual><geometry><sphere radius="1"/></geometry></visual>
    <collision>
      <origin xyz="0.065 0.05 0.01" rpy="0 0 1.5707963267948966"/>
      <geometry><box size="0.04 0.03 0.02"/></geometry>
    </collision>
  </link>
  <link name="top">
    <collision>
      <origin xyz="0 0 0.005"/>
      <geometry><mesh filename="meshes/cube.stl" scale="0.001 0.001 0.001"/></geometry>
    </collision>
  </link>
  <joint name="fix" type="{joint_type}">
    <parent link="base"/><child link="top"/>
    <origin xyz="0.065 0.05 0.02"/>
  </joint>
</robot>
"""


def write_urdf(tmp_path: Path, text: str) -> Path:
    (tmp_path / "meshes").mkdir(exist_ok=True)
    trimesh.creation.box(extents=(20.0, 20.0, 10.0)).export(tmp_path / "meshes" / "cube.stl")
    path = tmp_path / "thing.urdf"
    path.write_text(text)
    return path


def test_urdf_collision_geometry_is_placed_by_origins_and_fixed_joints(tmp_path: Path) -> None:
    path = write_urdf(tmp_path, URDF.replace("{joint_type}", "fixed"))
    obj = make_object(path, WORKSPACE, fit=False)
    # the box, turned 90 deg about z, and the mm cube on it; the visual sphere is ignored
    assert np.allclose(obj.bounds_m, [[0.05, 0.03, 0.0], [0.08, 0.07, 0.03]], atol=1e-7)
    upper = obj.vertices_m[obj.vertices_m[:, 2] > 0.02 + 1e-7]
    assert len(upper) > 0
    assert np.allclose(upper.min(axis=0), [0.055, 0.04, 0.03], atol=1e-7)
    assert np.allclose(upper.max(axis=0), [0.075, 0.06, 0.03], atol=1e-7)
    assert_rests_inside(make_object(path, WORKSPACE))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('type="{joint_type}"', 'type="revolute"', "revolute"),
        ("<box ", "<capsule ", "capsule"),
        ('filename="meshes/', 'filename="package://thing/meshes/', "relative"),
        ('size="0.04 0.03 0.02"', 'size="0.04 0.03"', "3 finite numbers"),
        ('size="0.04 0.03 0.02"', 'size="0.04 0 0.02"', "> 0"),
        ('<link name="top">', "<link>", "a <link> has no name"),
        ('<parent link="base"/>', "", "must join two declared links"),
    ],
)
def test_urdf_with_unsupported_content_is_refused(tmp_path: Path, old: str, new: str, message: str) -> None:
    text = URDF.replace(old, new).replace("{joint_type}", "fixed")
    with pytest.raises(ValueError, match=re.escape(message)):
        make_object(write_urdf(tmp_path, text), WORKSPACE)


def urdf_with_mesh(filename: str, attributes: str = "") -> str:
    """A URDF of one link whose collision geometry is the mesh file ``filename``."""
    mesh = f'<mesh filename="{filename}"{attributes}/>'
    return f'<robot name="r"><link name="a"><collision><geometry>{mesh}</geometry></collision></link></robot>'


def test_urdf_mesh_scale_defaults_to_one(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(0.04, 0.03, 0.02))
    box.apply_translation((0.065, 0.05, 0.01))
    box.export(tmp_path / "box_m.stl")
    (tmp_path / "default.urdf").write_text(urdf_with_mesh("box_m.stl"))
    (tmp_path / "explicit.urdf").write_text(urdf_with_mesh("box_m.stl", ' scale="1 1 1"'))
    obj = make_object(tmp_path / "default.urdf", WORKSPACE, fit=False)
    assert np.allclose(obj.bounds_m, [[0.045, 0.035, 0.0], [0.085, 0.065, 0.02]], atol=1e-7)
    assert obj.cache_key() == make_object(tmp_path / "explicit.urdf", WORKSPACE, fit=False).cache_key()


def test_urdf_mesh_with_a_non_finite_vertex_is_refused(tmp_path: Path) -> None:
    box_file_with_vertex(tmp_path, ".obj", float("nan"))
    urdf = tmp_path / "nan.urdf"
    urdf.write_text(urdf_with_mesh("box.obj"))
    with pytest.raises(ValueError, match=re.escape("box.obj") + ".*non-finite"):
        make_object(urdf, WORKSPACE)


def test_urdf_missing_mesh_is_named(tmp_path: Path) -> None:
    text = URDF.replace("cube.stl", "gone.stl").replace("{joint_type}", "fixed")
    with pytest.raises(FileNotFoundError, match=re.escape("gone.stl")):
        make_object(write_urdf(tmp_path, text), WORKSPACE)


# ---------------------------------------------------------------------------------------- procedural


def test_procedural_shape_number_is_reproducible_and_families_differ() -> None:
    first = make_object("random:7", WORKSPACE)
    assert first.name == "random:train:7"
    assert np.array_equal(make_object("random:7", WORKSPACE).vertices_m, first.vertices_m)
    assert make_object("random:train:7", WORKSPACE).cache_key() == first.cache_key()
    test = make_object("random-test:7", WORKSPACE)
    assert test.name == "random:test:7"
    assert test.cache_key() != first.cache_key()


def test_random_draws_new_shapes_reproducibly_from_rng() -> None:
    rng = np.random.default_rng(123)
    shapes = [make_object("random", WORKSPACE, rng) for _ in range(3)]
    assert len({shape.cache_key() for shape in shapes}) == 3
    assert all(shape.name.startswith("random:train:") for shape in shapes)
    again = np.random.default_rng(123)
    assert [make_object("random", WORKSPACE, again).cache_key() for _ in range(3)] == [s.cache_key() for s in shapes]
    for shape in shapes:  # the name rebuilds the shape
        assert make_object(shape.name, WORKSPACE).cache_key() == shape.cache_key()
    assert make_object("random-test", WORKSPACE, np.random.default_rng(123)).name.startswith("random:test:")


@pytest.mark.parametrize("family", ["random", "random-test"])
def test_procedural_shapes_rest_inside_the_workspace(family: str) -> None:
    keys = set()
    for number in range(50):
        obj = make_object(f"{family}:{number}", WORKSPACE)
        assert_rests_inside(obj, margin_m=0.010)
        keys.add(obj.cache_key())
    assert len(keys) == 50


def test_procedural_shapes_need_room_for_their_margin() -> None:
    with pytest.raises(ValueError, match="too small"):
        make_object("random:0", Workspace(size_x_m=0.025))


def test_random_without_a_generator_is_refused() -> None:
    with pytest.raises(ValueError, match="rng"):
        make_object("random", WORKSPACE)
    with pytest.raises(TypeError, match="Generator"):
        make_object("random-test", WORKSPACE, rng=np.random.RandomState(0))
    for bad in ("random:-1", "random:abc", "random-test:1.5", "random:train:"):
        with pytest.raises(ValueError, match="SEED"):
            make_object(bad, WORKSPACE)
