"""Packaging: the metadata setuptools reads without deprecation, dependencies declared where they are
imported, no pybullet banner, and what the tools write kept out of git."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import subprocess
import sys
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tactile_env", "agents", "tactile_bench", "train", "benchmarks")
FIRST_PARTY = {*PACKAGES, "tests", "docs"}


@pytest.fixture(scope="module")
def project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _name(requirement: str) -> str:
    """The normalised distribution name of a requirement (PEP 503)."""
    match = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", requirement)
    assert match, requirement
    return re.sub(r"[-_.]+", "-", match.group()).lower()


def _imported_modules(paths: list[Path]) -> dict[str, Path]:
    """The top-level modules the files import (at any depth of the code), each with a file that does."""
    modules: dict[str, Path] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                modules.setdefault(name.partition(".")[0], path)
    return modules


def _distributions(modules: dict[str, Path]) -> dict[str, Path]:
    """The distributions the third-party modules come from (normalised names), each with a file that imports it."""
    by_module = importlib.metadata.packages_distributions()
    found: dict[str, Path] = {}
    for module, path in modules.items():
        if module in sys.stdlib_module_names or module in FIRST_PARTY:
            continue
        assert module in by_module, f"{path} imports {module}, which no installed distribution provides"
        for distribution in by_module[module]:
            found.setdefault(_name(distribution), path)
    return found


def _extra(project: dict, name: str) -> set[str]:
    """The distributions of an optional extra, with the extras it names (``tactile-explore[a,b]``) expanded."""
    names: set[str] = set()
    for requirement in project["project"]["optional-dependencies"][name]:
        if _name(requirement) == "tactile-explore":
            for included in re.search(r"\[(.*)\]", requirement).group(1).split(","):
                names |= _extra(project, included.strip())
        else:
            names.add(_name(requirement))
    return names


def test_the_license_is_an_spdx_string_for_a_setuptools_that_reads_it(project: dict) -> None:
    assert project["project"]["license"] == "MIT"  # not the deprecated {text = ...} table
    (setuptools,) = (r for r in project["build-system"]["requires"] if _name(r) == "setuptools")
    minimum = re.search(r">=\s*(\d+)", setuptools)
    assert minimum and int(minimum.group(1)) >= 77  # the first setuptools with project.license as SPDX


def test_the_package_imports_only_what_it_declares(project: dict) -> None:
    runtime = {_name(r) for r in project["project"]["dependencies"]}
    optional = set().union(*(_extra(project, name) for name in project["project"]["optional-dependencies"]))
    package_files = [path for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))]
    used = _distributions(_imported_modules(package_files))
    undeclared = {name: str(path) for name, path in used.items() if name not in runtime | optional}
    assert not undeclared, f"imported but declared in no dependency list: {undeclared}"
    unused = runtime - set(used)
    assert not unused, f"runtime dependencies that no module of the package imports: {sorted(unused)}"


def test_the_tests_need_only_the_dev_extra(project: dict) -> None:
    runtime = {_name(r) for r in project["project"]["dependencies"]}
    dev = _extra(project, "dev")
    used = _distributions(_imported_modules(sorted((ROOT / "tests").rglob("*.py"))))
    missing = {name: str(path) for name, path in used.items() if name not in runtime | dev}
    assert not missing, f"the tests import what make install (.[dev]) does not install: {missing}"


def test_scikit_learn_is_the_tests_reference_only(project: dict) -> None:
    assert "scikit-learn" not in {_name(r) for r in project["project"]["dependencies"]}
    assert "scikit-learn" in _extra(project, "test")
    assert {"pytest", "scikit-learn"} <= _extra(project, "dev")


def test_the_video_extra_writes_mp4(project: dict) -> None:
    video = project["project"]["optional-dependencies"]["video"]
    assert {_name(r) for r in video} == {"imageio", "imageio-ffmpeg"}
    assert _extra(project, "video") <= _extra(project, "dev")


def test_what_the_tools_write_is_ignored_by_git() -> None:
    ignored = set((ROOT / ".gitignore").read_text(encoding="utf-8").split())
    assert {"logs/", "results/", "runs/"} <= ignored  # logs/: rl-zoo3's output


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *argv], cwd=ROOT, capture_output=True, text=True, timeout=120, check=True)


def test_importing_the_simulation_prints_nothing() -> None:
    done = _run("-c", "import tactile_env.sim")
    assert (done.stdout, done.stderr) == ("", "")  # no "pybullet build time: ..."


def test_the_command_help_has_no_pybullet_banner() -> None:
    done = _run("-m", "tactile_bench", "--help")
    assert done.stdout.startswith("usage: tactile-explore")
    assert "pybullet" not in done.stderr and "build time" not in done.stdout
