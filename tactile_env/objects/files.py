"""Reading mesh files: one triangle mesh, in the file's units, from an .obj, .stl or .urdf file.

``.obj`` and ``.stl`` files are loaded with trimesh, their scenes merged into one mesh, a
non-finite vertex refused (trimesh alone would drop it and its faces without a word). A
``.urdf`` file is read as one static object, the union of its links' ``<collision>``
geometries placed by their origins and fixed joints; the rules are those of
:func:`tactile_env.objects.make_object`'s "Mesh files" section.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import cast

import numpy as np
import trimesh


def load_mesh_file(path: Path) -> trimesh.Trimesh:
    """One triangle mesh from an .obj, .stl (or other trimesh format) file, scenes merged, in file units.

    Args:
        path: the file.

    Returns:
        The mesh, processed as ``trimesh.load(path, force="mesh")`` would.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file cannot be read, has a non-finite vertex, or holds no triangles.
    """
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    try:
        # trimesh's processing drops non-finite vertices, and the faces that use them, without a
        # word: the file's geometries are read unprocessed, checked, and only then processed and
        # merged as trimesh.load(path, force="mesh") would.
        scene = trimesh.load_scene(path, process=False)
        geometries = [geometry for geometry in scene.geometry.values() if isinstance(geometry, trimesh.Trimesh)]
        n_vertices = sum(len(geometry.vertices) for geometry in geometries)
        n_non_finite = sum(
            int(np.count_nonzero(~np.isfinite(geometry.vertices).all(axis=1))) for geometry in geometries
        )
        if n_non_finite == 0:
            for geometry in geometries:
                geometry.process()
            mesh = scene.to_mesh()
    except Exception as exc:  # trimesh's loaders raise many types on malformed input
        raise ValueError(f"cannot read mesh file {path}: {type(exc).__name__}: {exc}") from exc
    if n_non_finite > 0:
        raise ValueError(
            f"mesh file {path} has non-finite (NaN or inf) coordinates in {n_non_finite} of its {n_vertices} "
            "vertices; every vertex coordinate must be a finite number"
        )
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"mesh file {path} holds no triangles (empty, or not a mesh in that format)")
    return mesh


def load_urdf(path: Path) -> trimesh.Trimesh:
    """One mesh [URDF metres] of all links' collision geometry, links placed by fixed joints.

    Args:
        path: the .urdf file.

    Returns:
        The union of the collision geometries (see the module docstring).

    Raises:
        FileNotFoundError: the file, or a mesh it refers to, does not exist.
        ValueError: the file is not valid XML or holds unsupported content.
    """
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"URDF {path} is not valid XML: {exc}") from exc
    if root.tag != "robot":
        raise ValueError(f"URDF {path}: the root element must be <robot>, got <{root.tag}>")
    links: dict[str, ET.Element] = {}
    for link in root.findall("link"):
        link_name = link.get("name")
        if link_name is None:
            raise ValueError(f"URDF {path}: a <link> has no name")
        links[link_name] = link
    parents: dict[str, tuple[str, np.ndarray]] = {}
    for joint in root.findall("joint"):
        joint_name, joint_type = joint.get("name"), joint.get("type")
        if joint_type != "fixed":
            raise ValueError(
                f"URDF {path}: joint {joint_name!r} is {joint_type!r}; only fixed joints are supported "
                "(the object is static)"
            )
        parent, child = joint.find("parent"), joint.find("child")
        parent_name = None if parent is None else parent.get("link")
        child_name = None if child is None else child.get("link")
        if parent_name is None or child_name is None or parent_name not in links or child_name not in links:
            raise ValueError(f"URDF {path}: joint {joint_name!r} must join two declared links")
        if child_name in parents:
            raise ValueError(f"URDF {path}: link {child_name!r} has more than one parent joint")
        parents[child_name] = (parent_name, _urdf_origin(joint.find("origin"), path))

    def link_pose(name: str) -> np.ndarray:
        pose, seen = np.eye(4), {name}
        while name in parents:
            name, joint_pose = parents[name]
            if name in seen:
                raise ValueError(f"URDF {path}: the joints form a loop through link {name!r}")
            seen.add(name)
            pose = joint_pose @ pose
        return pose

    parts = []
    for link_name, link in links.items():
        for collision in link.findall("collision"):
            geometry = collision.find("geometry")
            if geometry is None or len(geometry) != 1:
                raise ValueError(f"URDF {path}: a <collision> of link {link_name!r} needs exactly one <geometry> shape")
            shape = geometry[0]
            build = _URDF_GEOMETRIES.get(shape.tag)
            if build is None:
                raise ValueError(
                    f"URDF {path}: link {link_name!r} has collision geometry <{shape.tag}>; "
                    f"supported: {', '.join(_URDF_GEOMETRIES)}"
                )
            mesh = build(shape, path)
            mesh.apply_transform(link_pose(link_name) @ _urdf_origin(collision.find("origin"), path))
            parts.append(mesh)
    if not parts:
        raise ValueError(f"URDF {path} has no <collision> geometry")
    # a list of meshes concatenates to a mesh (trimesh declares the general Geometry)
    return cast(trimesh.Trimesh, trimesh.util.concatenate(parts))


def _urdf_floats(element: ET.Element, attribute: str, count: int, default: str | None, path: Path) -> np.ndarray:
    text = element.get(attribute, default)
    if text is None:
        raise ValueError(f"URDF {path}: <{element.tag}> needs a {attribute!r} attribute")
    try:
        values = np.array([float(word) for word in text.split()])
    except ValueError:
        raise ValueError(f"URDF {path}: <{element.tag} {attribute}={text!r}> is not a list of numbers") from None
    if len(values) != count or not np.all(np.isfinite(values)):
        raise ValueError(f"URDF {path}: <{element.tag} {attribute}={text!r}> needs {count} finite numbers")
    return values


def _urdf_positive(
    element: ET.Element, attribute: str, count: int, path: Path, default: str | None = None
) -> np.ndarray:
    values = _urdf_floats(element, attribute, count, default, path)
    if np.any(values <= 0.0):
        raise ValueError(f"URDF {path}: <{element.tag} {attribute}> must be > 0, got {element.get(attribute)!r}")
    return values


def _urdf_origin(element: ET.Element | None, path: Path) -> np.ndarray:
    """The 4 x 4 transform of an <origin xyz rpy> (URDF: fixed-axis roll, pitch, yaw; missing -> identity)."""
    if element is None:
        return np.eye(4)
    xyz = _urdf_floats(element, "xyz", 3, "0 0 0", path)
    roll, pitch, yaw = _urdf_floats(element, "rpy", 3, "0 0 0", path)
    transform = trimesh.transformations.euler_matrix(roll, pitch, yaw, "sxyz")
    transform[:3, 3] = xyz
    return transform


def _urdf_box(element: ET.Element, path: Path) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=_urdf_positive(element, "size", 3, path))


def _urdf_cylinder(element: ET.Element, path: Path) -> trimesh.Trimesh:
    (radius,) = _urdf_positive(element, "radius", 1, path)
    (length,) = _urdf_positive(element, "length", 1, path)
    return trimesh.creation.cylinder(radius=radius, height=length, sections=48)


def _urdf_sphere(element: ET.Element, path: Path) -> trimesh.Trimesh:
    (radius,) = _urdf_positive(element, "radius", 1, path)
    return trimesh.creation.icosphere(subdivisions=3, radius=radius)


def _urdf_mesh(element: ET.Element, path: Path) -> trimesh.Trimesh:
    filename = element.get("filename")
    if not filename:
        raise ValueError(f"URDF {path}: <mesh> needs a 'filename' attribute")
    if "://" in filename and not filename.startswith("file://"):
        raise ValueError(f"URDF {path}: mesh filename {filename!r}: only paths relative to the URDF file are supported")
    mesh_path = path.parent / filename.removeprefix("file://")
    if not mesh_path.is_file():
        raise FileNotFoundError(f"mesh file {mesh_path} (referred to by URDF {path}) not found")
    default_scale = "1 1 1"  # the URDF specification's default
    count = 1 if len(element.get("scale", default_scale).split()) == 1 else 3
    scale = _urdf_positive(element, "scale", count, path, default_scale) * np.ones(3)
    mesh = load_mesh_file(mesh_path)
    mesh.apply_transform(np.diag(np.append(scale, 1.0)))
    return mesh


_URDF_GEOMETRIES: Mapping[str, Callable[[ET.Element, Path], trimesh.Trimesh]] = MappingProxyType(
    {"box": _urdf_box, "cylinder": _urdf_cylinder, "sphere": _urdf_sphere, "mesh": _urdf_mesh}
)

MESH_LOADERS: Mapping[str, Callable[[Path], trimesh.Trimesh]] = MappingProxyType(
    {".obj": load_mesh_file, ".stl": load_mesh_file, ".urdf": load_urdf}
)
"""The reader of each mesh file suffix (lower case)."""

MESH_SUFFIXES: tuple[str, ...] = tuple(MESH_LOADERS)
"""The mesh file suffixes an object spec may end in (any case): .obj, .stl, .urdf."""
