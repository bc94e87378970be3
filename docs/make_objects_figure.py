"""Render the six built-in objects into docs/objects.png.

Run from the repository root, with the package installed (``pip install -e .``) or on the path:
``PYTHONPATH=. python docs/make_objects_figure.py [output.png]``.
Each panel shows one object in the default workspace, axes in mm.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from tactile_bench.figure_style import new_figure, save_figure
from tactile_env.objects import OBJECT_NAMES, make_object
from tactile_env.workspace import Workspace


def main(output: Path) -> None:
    workspace = Workspace()
    figure = new_figure(figsize=(12, 7))  # [in]
    for index, name in enumerate(OBJECT_NAMES):
        obj = make_object(name, workspace)
        vertices_mm = obj.vertices_m * 1e3
        ax = figure.add_subplot(2, 3, index + 1, projection="3d")
        ax.plot_trisurf(
            vertices_mm[:, 0],
            vertices_mm[:, 1],
            vertices_mm[:, 2],
            triangles=obj.faces,
            color="burlywood",
            edgecolor="none",
            shade=True,
        )
        size_mm = np.array([workspace.size_x_m, workspace.size_y_m, workspace.height_m]) * 1e3
        ax.set_xlim(0.0, size_mm[0])
        ax.set_ylim(0.0, size_mm[1])
        ax.set_zlim(0.0, size_mm[2])
        ax.set_box_aspect(size_mm)
        ax.view_init(elev=28.0, azim=-60.0)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        low, high = obj.bounds_m * 1e3
        ax.set_title(f"{name}: {high[0] - low[0]:.1f} x {high[1] - low[1]:.1f} x {obj.height_m * 1e3:.1f} mm")
    figure.tight_layout()
    save_figure(figure, output)
    print(f"wrote {output}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("objects.png"))
