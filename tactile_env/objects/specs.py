"""The grammar of object specs, and :func:`make_object`, which builds the object a spec names.

One spec names one object: a built-in name, a mesh file path, or a procedural shape
("random", "random-test", "random:SEED", "random-test:SEED", and the names the shapes carry,
"random:train:SEED", "random:test:SEED"). A list of specs, as every entry point (env,
benchmark, training) takes it, is expanded by :func:`expand_object_specs`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tactile_env.objects.builtins import OBJECT_NAMES, make_builtin
from tactile_env.objects.files import MESH_LOADERS, MESH_SUFFIXES
from tactile_env.objects.fitting import make_from_file
from tactile_env.objects.mesh import ObjectMesh
from tactile_env.objects.procedural import make_procedural
from tactile_env.validation import check_number
from tactile_env.workspace import Workspace

#: The procedural families drawn anew at every episode (each reset draws a fresh shape).
FAMILY_SPECS: tuple[str, ...] = ("random", "random-test")

_RANDOM_NAME = re.compile(r"random:(?P<family>train|test):(?P<seed>[^:]*)")
_RANDOM_SPEC = re.compile(r"random(?P<test>-test)?(?::(?P<seed>.*))?")
_SHAPE_RANGE = re.compile(r"(?P<family>random|random-test):(?P<first>\d+)-(?P<last>\d+)")
_SPEC_FORMS = (
    f"a built-in name ({', '.join(OBJECT_NAMES)}), "
    f"a mesh file path ending in {', '.join(MESH_SUFFIXES)}, "
    "or a procedural shape: 'random', 'random-test' (drawn from rng), "
    "'random:SEED', 'random-test:SEED' (SEED an integer >= 0), "
    "'random:A-B', 'random-test:A-B' (shapes A to B) in lists"
)


def expand_object_specs(
    spec: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], *, allow_families: bool = True
) -> list[str]:
    """The one grammar of object lists, used by every entry point (env, benchmark, training).

    A string is split at commas; a sequence is taken entry by entry (use one for paths that
    contain commas). Each entry is stripped, then expanded:

    * ``all``: the six built-ins, :data:`~tactile_env.objects.builtins.OBJECT_NAMES`;
    * ``random:A-B`` / ``random-test:A-B`` (A <= B, integers >= 0): the fixed shapes A to B,
      inclusive, of the train / test family, ``random:A`` ... ``random:B``;
    * anything else is kept as one object spec, checked by :func:`make_object` when built.

    Args:
        spec: the list, as a comma-separated string or a sequence of entries.
        allow_families: accept ``random`` / ``random-test`` (a new shape every episode).
            A benchmark needs fixed objects, so that every agent meets the same ones.

    Returns:
        The object specs, one per object.

    Raises:
        ValueError: an empty list or entry, an empty range, or a family where none is allowed.
        TypeError: an entry that is not a string or a path.
    """
    if isinstance(spec, str | os.PathLike):
        entries: list[Any] = os.fspath(spec).split(",")
    elif isinstance(spec, Sequence):
        entries = list(spec)
    else:
        raise TypeError(f"an object list must be a string or a sequence of strings, got {spec!r}")
    names: list[str] = []
    for entry in entries:
        if not isinstance(entry, str | os.PathLike):
            raise TypeError(f"object specs must be strings, got {entry!r}")
        entry = os.fspath(entry).strip()
        if not entry:
            raise ValueError(
                f"empty object spec in {spec!r}; expected 'all' or a comma-separated list of {_SPEC_FORMS}"
            )
        if entry in FAMILY_SPECS and not allow_families:
            raise ValueError(
                f"{entry!r} draws a new shape every episode; here the objects must be fixed: "
                f"use {entry}:SEED or a range {entry}:A-B"
            )
        shape_range = _SHAPE_RANGE.fullmatch(entry)
        if shape_range is not None:
            first, last = int(shape_range["first"]), int(shape_range["last"])
            if last < first:
                raise ValueError(f"empty shape range {entry!r}: {last} < {first}")
            names.extend(f"{shape_range['family']}:{k}" for k in range(first, last + 1))
        else:
            names.extend(OBJECT_NAMES if entry == "all" else [entry])
    if not names:
        raise ValueError(f"empty object spec {spec!r}; expected 'all' or a comma-separated list of {_SPEC_FORMS}")
    return names


def make_object(
    spec: str | os.PathLike[str],
    workspace: Workspace,
    rng: np.random.Generator | None = None,
    *,
    fit: bool = True,
    scale: float | None = None,
) -> ObjectMesh:
    """Build the object named by ``spec``, resting on the table inside ``workspace``.

    Mesh files. A mesh of more than :data:`~tactile_env.objects.simplification.MAX_MESH_FACES`
    triangles is first simplified to at most that many by vertex clustering, which keeps
    flat faces, sharp edges and corners, and stays inside the file's bounding box with its
    lowest point at the file's; the simplified mesh is the object, simulated and scanned
    alike.

    With ``fit=True`` the mesh is turned onto its most probable stable resting pose (the
    quasi-static drop model of trimesh ``compute_stable_poses``, on the convex hull; the
    centre of mass is that of the solid if the mesh is a closed volume, else that of its
    convex hull). If no stable pose can be computed the file's orientation is kept, with a
    ``RuntimeWarning``. It is then turned about z so its footprint's smallest bounding
    rectangle is axis-aligned, long side along x, scaled uniformly so the footprint fills
    at most 70 % of the workspace in x and in y and the height is at most min(50 mm,
    0.83 * height_m) (unless ``scale`` is given), centred in x and y at the workspace
    centre and lowered to min z = 0.

    With ``fit=False`` the coordinates (times ``scale`` if given) are used as they are and
    must lie in the workspace box, resting on the table: x, y inside the rectangle,
    0 <= z <= height_m and min z = 0, each within 1e-6 m.

    A .urdf file is read as one static object: the ``<collision>`` geometries of all links
    (box, cylinder, sphere, and mesh files relative to the URDF's folder, with their
    ``scale``), each placed by its collision ``<origin xyz rpy>`` in its link frame, links
    placed by the ``<origin>`` of the fixed joints along the chain from the root link (a
    link without a parent joint is at the identity). Visual geometry is ignored. Anything
    else that shapes the collision geometry (a link without a name, non-fixed joints, other geometry types,
    ``package://`` mesh paths, non-positive sizes) raises ``ValueError``.

    Args:
        spec: one of

            * a built-in name, one of :data:`~tactile_env.objects.builtins.OBJECT_NAMES`
              (sizes in :mod:`tactile_env.objects.builtins`), centred in the workspace;
            * a path ending in .obj, .stl or .urdf (any case), see "Mesh files" above;
            * "random" / "random-test": a new shape of the train / test family, shape number
              ``k = rng.integers(2**31)``, named f"random:train:{k}" / f"random:test:{k}";
            * "random:SEED" / "random-test:SEED" (SEED an integer >= 0): shape number SEED of
              the train / test family; the names "random:train:SEED" / "random:test:SEED" that
              the shapes carry are accepted too.
        workspace: the box the object must fit in.
        rng: the generator "random" and "random-test" draw the shape number from (the env's
            ``np_random``); unused by the other forms.
        fit: mesh files only: put the mesh on its most stable face and scale it to fit (True),
            or take its coordinates as metres in the workspace frame (False).
        scale: mesh files only: a uniform scale factor (> 0) applied to the file's units,
            replacing the automatic one; the mesh is still rested and centred if ``fit``.

    Returns:
        The object in the workspace frame [m]. Face winding of mesh files is made consistent
        and outward by trimesh ``fix_normals``.

    Raises:
        ValueError: an unknown spec (the message lists the allowed forms), a missing ``rng``
            for "random", an invalid ``scale``, a broken or empty mesh file or one with a
            non-finite vertex, unsupported URDF content, or an object that does not fit in the
            workspace.
        FileNotFoundError: a mesh file (or a mesh a URDF refers to) does not exist.
        TypeError: ``spec`` is not a str or path, or ``rng`` is not a ``numpy.random.Generator``.
    """
    scale = None if scale is None else check_number("scale", scale, strictly_positive=True)
    name = os.fspath(spec) if isinstance(spec, str | os.PathLike) else None
    if not isinstance(name, str):
        raise TypeError(f"object spec must be a str or an os.PathLike path, got {spec!r}; expected {_SPEC_FORMS}")
    spec = name.strip()
    if spec in OBJECT_NAMES:
        return make_builtin(spec, workspace)
    procedural = _parse_procedural_spec(spec, rng)
    if procedural is not None:
        return make_procedural(*procedural, workspace)
    loader = MESH_LOADERS.get(Path(spec).suffix.lower())
    if loader is not None:
        return make_from_file(Path(spec), loader, workspace, fit=fit, scale=scale)
    raise ValueError(f"unknown object {spec!r}: expected {_SPEC_FORMS}")


def _parse_procedural_spec(spec: str, rng: np.random.Generator | None) -> tuple[str, int] | None:
    """(family, shape number) for a procedural spec, None if ``spec`` is not one."""
    named = _RANDOM_NAME.fullmatch(spec)
    match = named or _RANDOM_SPEC.fullmatch(spec)
    if match is None:
        return None
    family = named["family"] if named else ("test" if match["test"] else "train")
    seed = match["seed"]
    if seed is None:
        if rng is None:
            raise ValueError(f"object spec {spec!r} draws a new shape and needs rng (a numpy.random.Generator)")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        return family, int(rng.integers(2**31))
    if not re.fullmatch(r"\d+", seed.strip()):
        raise ValueError(f"object spec {spec!r}: SEED must be an integer >= 0; expected {_SPEC_FORMS}")
    return family, int(seed)
