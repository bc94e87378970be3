"""Redraw the figures of every benchmark in docs/ from its committed results, without running it again.

For each folder ``docs/NAME/`` with a ``results.csv.gz`` (written by ``docs/make_benchmarks.sh``),
``rmse_curves.png`` (paper Fig. 7) and ``contact_locations.png`` (paper Fig. 8) are drawn again by
:func:`tactile_bench.plots.draw_benchmark_figures`, with the env arguments recorded in the
folder's ``summary.json``. The benchmark surfaces behind Fig. 8 are scanned (or read from the
scan cache) at the seeds the CSV records. ``docs/objects.png`` has its own script,
``docs/make_objects_figure.py``.

Run from the repository root: ``.venv/bin/python docs/make_figures.py [NAME ...]`` (default: every
benchmark folder).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tactile_bench.plots import draw_benchmark_figures
from tactile_bench.runner import run_seed
from tactile_bench.summary import load_curves

DOCS = Path(__file__).resolve().parent

#: The base seed of the benchmarks of docs/make_benchmarks.sh (tactile-explore's default ``--seed``).
BASE_SEED = 0

#: The run index Fig. 8 shows.
SHOWN_RUN = 0


def benchmark_folders(names: Sequence[str]) -> list[Path]:
    """The benchmark folders of docs/ to redraw.

    Args:
        names: folder names in docs/; empty for all that hold a ``results.csv.gz``.

    Returns:
        The folders, sorted.

    Raises:
        SystemExit: a named folder has no ``results.csv.gz``.
    """
    if not names:
        return sorted(path.parent for path in DOCS.glob("*/results.csv.gz"))
    folders = [DOCS / name for name in names]
    missing = [str(folder) for folder in folders if not (folder / "results.csv.gz").is_file()]
    if missing:
        raise SystemExit(f"no results.csv.gz in {', '.join(missing)}")
    return folders


def recorded_env_kwargs(folder: Path) -> dict[str, Any]:
    """The env arguments the benchmark ran with, from its ``summary.json`` (none without one).

    Args:
        folder: the benchmark folder.

    Returns:
        The env arguments.

    Raises:
        SystemExit: ``summary.json`` is not JSON or its ``env_kwargs`` not an object.
    """
    path = folder / "summary.json"
    if not path.is_file():
        return {}
    try:
        env_kwargs = json.loads(path.read_text(encoding="utf-8")).get("env_kwargs", {})
    except (UnicodeDecodeError, json.JSONDecodeError, AttributeError) as error:
        raise SystemExit(f"{path} is not a benchmark summary: {error}") from None
    if not isinstance(env_kwargs, dict):
        raise SystemExit(f"{path}: env_kwargs must be an object, got {env_kwargs!r}")
    return env_kwargs


def check_recorded_seeds(csv_text: str, objects: Sequence[str], where: Path) -> None:
    """Fail unless the seeds of the shown run in the CSV are those of :data:`BASE_SEED`.

    Args:
        csv_text: the results CSV.
        objects: the object specs of the benchmark.
        where: the file, for the message.

    Raises:
        SystemExit: a run of :data:`SHOWN_RUN` recorded another seed (another ``--seed``).
    """
    recorded = {row["object"]: int(row["seed"]) for row in csv.DictReader(io.StringIO(csv_text))
                if row["run"] == str(SHOWN_RUN)}  # fmt: skip
    for obj in objects:
        expected = run_seed(BASE_SEED, obj, SHOWN_RUN)
        if recorded.get(obj) != expected:
            raise SystemExit(
                f"{where}: run {SHOWN_RUN} on {obj!r} has seed {recorded.get(obj)}, not {expected} of base seed "
                f"{BASE_SEED}; was it run with another --seed?"
            )


def redraw(folder: Path) -> tuple[Path, Path]:
    """Both figures of one benchmark folder, from its ``results.csv.gz``.

    Args:
        folder: the benchmark folder.

    Returns:
        The two image files written.
    """
    text = gzip.decompress((folder / "results.csv.gz").read_bytes()).decode("utf-8")
    with tempfile.TemporaryDirectory() as scratch:
        results_csv = Path(scratch) / "results.csv"
        results_csv.write_text(text, encoding="utf-8")
        curves = load_curves(results_csv)
    check_recorded_seeds(text, curves.objects, folder / "results.csv.gz")
    return draw_benchmark_figures(curves, folder, recorded_env_kwargs(folder), base_seed=BASE_SEED, run=SHOWN_RUN)


def main(argv: Sequence[str] | None = None) -> int:
    """Redraw the figures of the named benchmark folders (all by default).

    Args:
        argv: the folder names; None reads ``sys.argv``.

    Returns:
        The exit status, 0.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="benchmark folders in docs/ (default: all with a results.csv.gz)")
    args = parser.parse_args(argv)
    for folder in benchmark_folders(args.names):
        for path in redraw(folder):
            print(path.relative_to(DOCS.parent), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
