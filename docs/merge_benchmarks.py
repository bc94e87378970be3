"""Merge the results of benchmarks run on the same objects and seeds into one table.

A new agent can then be compared with agents measured earlier, without running them again: every
run's seed depends only on the base seed, the object spec and the run index
(:func:`tactile_bench.runner.run_seed`), so runs of the same object and index met the same episode.
The merge refuses rows whose seed differs from the first file's for the same (object, run).

    .venv/bin/python docs/merge_benchmarks.py OUT RESULTS.csv[.gz] ... [--rename OLD=NEW ...] [--drop AGENT ...]

writes ``OUT/results.csv``, ``OUT/summary.json``, ``OUT/summary.md`` (p-values against gpc) and
the two figures.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
from collections.abc import Sequence
from pathlib import Path

from tactile_bench.plots import draw_benchmark_figures
from tactile_bench.summary import load_curves, markdown_table, write_summary


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a results CSV, gzipped or not."""
    data = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()
    return list(csv.DictReader(io.StringIO(data.decode())))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("results", type=Path, nargs="+")
    parser.add_argument("--rename", nargs="*", default=[], metavar="OLD=NEW", help="agent names to change")
    parser.add_argument("--drop", nargs="*", default=[], metavar="AGENT", help="agents to leave out")
    parser.add_argument("--reference", default="gpc")
    args = parser.parse_args(argv)
    renames = dict(item.split("=", 1) for item in args.rename)
    rows: list[dict[str, str]] = []
    seeds: dict[tuple[str, str], str] = {}
    for path in args.results:
        for row in read_rows(path):
            row["agent"] = renames.get(row["agent"], row["agent"])
            if row["agent"] in args.drop:
                continue
            key = (row["object"], row["run"])
            if seeds.setdefault(key, row["seed"]) != row["seed"]:
                parser.error(
                    f"{path}: run {key} has seed {row['seed']}, not {seeds[key]} as before: not the same episodes"
                )
            rows.append(row)
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "results.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    curves = load_curves(args.out / "results.csv")
    summary = write_summary(curves, args.out, target_rmse_mm=3.0, reference=args.reference)
    draw_benchmark_figures(curves, args.out)
    print(markdown_table(summary))


if __name__ == "__main__":
    main()
