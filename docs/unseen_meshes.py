"""Copy the meshes of the unseen-mesh benchmark out of the installed pybullet_data, and print their object list.

The meshes come with pybullet (its ``pybullet_data`` package) and are not redistributed here:
this script copies them into ``results/unseen_meshes/`` (ignored by git) and checks their SHA-256
against the files the README's table was measured on. The benchmark names them by that relative
path, so every clone draws the same run seeds (a run's seed depends on its object spec).

    .venv/bin/python docs/unseen_meshes.py      # prints the --objects list

No agent was trained or tuned on these meshes: the learned explorer saw procedural train-family
shapes only, and the fixed agents have no parameters fitted to objects.
"""

from __future__ import annotations

import hashlib
import shutil
import sys
from pathlib import Path

import pybullet_data

OUT_DIR = Path("results/unseen_meshes")
#: Path inside pybullet_data -> SHA-256 of the file measured (pybullet 3.2.7).
MESHES = {
    "bunny.obj": "cf22c66f64f5ffec529bc0df1025b72c6b07f1715be2784f51e02a5a4d6e61f5",
    "duck.obj": "354cf4615905e4aabb66a8525b41bf271a506dc1bf94ecc2e4abcea48eb0e4bb",
    "teddy2_VHACD_CHs.obj": "f1aa961b002b84dd90c69f4caa91e52f23e0a33e8a17ba227857024d097c808a",
    "lego/lego.obj": "6b3c2b7eef18e020bf21811120a9e95de366e5385e091ea3f289a343dfa4643d",
    "random_urdfs/000/000.obj": "bba1d98d7396b977aac3980c1898f423d1a766d0e1ac430c1cd37500bf0b4194",
    "random_urdfs/001/001.obj": "acdf32f4fc704709e0b5f9e8090e27674d4fa1da63a85a53af63d828d0aeb908",
    "random_urdfs/002/002.obj": "c4b4d0b03c0a4b0abab71b302aa6b51c207fabac2c80c84d37f3f6763fb8d0c5",
    "random_urdfs/003/003.obj": "9a5883ce27d357f2863b2358f804441f67be77cabcda98ba87e6574d5ce1b80e",
}


def sha256(path: Path) -> str:
    """The hex SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main() -> None:
    source_dir = Path(pybullet_data.getDataPath())
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    specs = []
    for name, expected in MESHES.items():
        source = source_dir / name
        if not source.is_file():
            sys.exit(f"{source} is missing: this pybullet_data does not ship {name}")
        target = OUT_DIR / Path(name).name
        shutil.copyfile(source, target)
        digest = sha256(target)
        if expected and digest != expected:
            sys.exit(f"{source} has SHA-256 {digest}, not {expected} as measured: another pybullet_data version")
        specs.append(target.as_posix())
    print(",".join(specs))


if __name__ == "__main__":
    main()
