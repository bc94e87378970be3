"""The six built-in objects (paper section IV-A, Fig. 4).

The paper's six wooden shapes are described only in words ("deliberately similar"); these are
our reading of them. Each is an extrusion along y of a profile z_top(x) in the x-z plane,
50 mm wide along y, with vertical side walls, a flat bottom on the table and vertical end
walls where the profile does not come down to the table. Each is centred (its footprint's
bounding box) at the workspace centre. Curved profiles are sampled every 0.5 mm along x;
piecewise-linear ones are built from their corners exactly. Below, u = 0 ... length is the
position along x from the object's left end, all sizes in mm:

==============  ==============  =============================================================
name            footprint x*y   top profile z_top(u)
==============  ==============  =============================================================
arch            70 x 50         end walls 20 high, then a circular arc (chord 70, rise 20,
                                radius 40.625) reaching 40 at the centre: smooth arched top.
sawtooth        70 x 50         a 20 high base with four teeth, each 17.5 long, rising
                                linearly from 20 to 30 over 14 and falling back over 3.5.
wave            70 x 50         25 + 10 sin(2 pi u / 70): one smooth peak (35 at u = 17.5)
                                and one smooth trough (15 at u = 52.5); end walls 25 high.
ridge           70 x 50         piecewise linear through (0, 25), (17.5, 35), (52.5, 15),
                                (70, 25): the wave's general shape with a sharp crest and a
                                sharp V-shaped trough.
block           66 x 50         flat top 30 long at 30 high; flat sloped faces with an 18 run
                                (59.0 deg to the table) that meet the table along straight,
                                sharp bottom edges.
rounded_block   79.6 x 50       the block's top and sloped faces, but each sloped face meets
                                the table through a concave circular fillet of radius 12,
                                tangent to the table 6.8 beyond the block's sharp edge and to
                                the sloped face 5.8 above the table.
==============  ==============  =============================================================

The paper says the last two differ only in their bottom edges, one straight and one curved;
a concave fillet is our reading of "curved", chosen because a finger tapping from above can
feel it (a convex rounding under the object would be hidden by the face above it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np

from tactile_env.objects.mesh import ObjectMesh
from tactile_env.objects.placement import centred_on_table, checked_object
from tactile_env.objects.primitives import CURVE_STEP_M, extrude_profile, samples
from tactile_env.workspace import Workspace

_Profile = Callable[[], tuple[np.ndarray, np.ndarray]]
"""x [m] from the object's centre and z_top [m] of a built-in's top profile."""

_WIDTH_M = 0.050


def _arch_profile() -> tuple[np.ndarray, np.ndarray]:
    half_length, wall, rise = 0.035, 0.020, 0.020
    radius = (half_length**2 + rise**2) / (2.0 * rise)  # circle through both wall tops and the apex
    x = samples(-half_length, half_length)
    return x, wall + np.sqrt(radius**2 - x**2) - (radius - rise)


def _sawtooth_profile() -> tuple[np.ndarray, np.ndarray]:
    length, n_teeth, base, depth, rise_fraction = 0.070, 4, 0.020, 0.010, 0.8
    tooth = length / n_teeth
    starts = -0.5 * length + tooth * np.arange(n_teeth)
    peaks = starts + rise_fraction * tooth
    x = np.append(np.column_stack([starts, peaks]).ravel(), 0.5 * length)
    z = np.append(np.tile([base, base + depth], n_teeth), base)
    return x, z


def _wave_profile() -> tuple[np.ndarray, np.ndarray]:
    length, middle, amplitude = 0.070, 0.025, 0.010
    x = samples(-0.5 * length, 0.5 * length)
    return x, middle + amplitude * np.sin(2.0 * np.pi * (x + 0.5 * length) / length)


def _ridge_profile() -> tuple[np.ndarray, np.ndarray]:
    x = np.array([-0.035, -0.0175, 0.0175, 0.035])
    return x, np.array([0.025, 0.035, 0.015, 0.025])


_BLOCK_HALF_TOP_M = 0.015
_BLOCK_RUN_M = 0.018
_BLOCK_HEIGHT_M = 0.030
_FILLET_RADIUS_M = 0.012


def _block_profile() -> tuple[np.ndarray, np.ndarray]:
    toe = _BLOCK_HALF_TOP_M + _BLOCK_RUN_M
    x = np.array([-toe, -_BLOCK_HALF_TOP_M, _BLOCK_HALF_TOP_M, toe])
    return x, np.array([0.0, _BLOCK_HEIGHT_M, _BLOCK_HEIGHT_M, 0.0])


def _rounded_block_profile() -> tuple[np.ndarray, np.ndarray]:
    toe = _BLOCK_HALF_TOP_M + _BLOCK_RUN_M
    slope_angle = math.atan2(_BLOCK_HEIGHT_M, _BLOCK_RUN_M)
    # A circle of radius r tangent to the table and to the sloped face touches each at
    # r tan(angle / 2) from the block's sharp bottom edge; its centre is r above the table.
    tangent = _FILLET_RADIUS_M * math.tan(0.5 * slope_angle)
    centre_x = -toe - tangent
    phi = np.linspace(
        -0.5 * np.pi, slope_angle - 0.5 * np.pi, max(2, math.ceil(_FILLET_RADIUS_M * slope_angle / CURVE_STEP_M) + 1)
    )
    fillet_x = centre_x + _FILLET_RADIUS_M * np.cos(phi)
    fillet_z = _FILLET_RADIUS_M * (1.0 + np.sin(phi))
    fillet_z[0] = 0.0
    x = np.concatenate([fillet_x, [-_BLOCK_HALF_TOP_M, _BLOCK_HALF_TOP_M], -fillet_x[::-1]])
    z = np.concatenate([fillet_z, [_BLOCK_HEIGHT_M, _BLOCK_HEIGHT_M], fillet_z[::-1]])
    return x, z


_PROFILES: Mapping[str, _Profile] = MappingProxyType(
    {
        "arch": _arch_profile,
        "sawtooth": _sawtooth_profile,
        "wave": _wave_profile,
        "ridge": _ridge_profile,
        "block": _block_profile,
        "rounded_block": _rounded_block_profile,
    }
)

OBJECT_NAMES: tuple[str, ...] = tuple(_PROFILES)
"""The built-in objects' names, in the paper's order: arch, sawtooth, wave, ridge, block, rounded_block."""


def make_builtin(name: str, workspace: Workspace) -> ObjectMesh:
    """The built-in object ``name``, centred in the workspace and resting on the table.

    Args:
        name: one of :data:`OBJECT_NAMES` (sizes in the module docstring).
        workspace: the box it must fit in.

    Returns:
        The object in the workspace frame [m].

    Raises:
        KeyError: ``name`` is not a built-in.
        ValueError: the object does not fit in the workspace.
    """
    vertices, faces = extrude_profile(*_PROFILES[name](), _WIDTH_M)
    return checked_object(name, centred_on_table(vertices, workspace), faces, workspace, "built-in object")
