"""The rooms' layering: a lower room never imports a higher one (read from the source, every module)."""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

#: room -> the rooms it must not import.
FORBIDDEN = {
    "tactile_env": {"agents", "train", "tactile_bench"},
    "agents": {"train", "tactile_bench"},
}


def imported_top_level_packages(package: Path) -> set[str]:
    """The top-level packages the modules of ``package`` (subpackages included) import, anywhere in the code."""
    found = set()
    for source in package.rglob("*.py"):
        for node in ast.walk(ast.parse(source.read_text(), filename=str(source))):
            if isinstance(node, ast.Import):
                found.update(alias.name.partition(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.partition(".")[0])
    return found


@pytest.mark.parametrize("room", list(FORBIDDEN))
def test_lower_rooms_import_no_higher_one(room):
    imported = imported_top_level_packages(REPO / room)
    assert room in imported and "numpy" in imported  # the scan sees the imports, subpackages included
    assert not imported & FORBIDDEN[room], f"{room} imports {sorted(imported & FORBIDDEN[room])}"


def test_the_scan_reads_subpackages():
    # tactile_env.objects is a package: its trimesh import is only seen through it.
    assert "trimesh" in imported_top_level_packages(REPO / "tactile_env" / "objects")
