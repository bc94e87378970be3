"""A small benchmark whose results are committed, so that a refactor can prove it changed nothing.

``python -m tests.reference_benchmark`` rewrites the reference files in ``tests/data/``; do that
only when a change of behaviour is intended, and say so in the commit. ``tests/test_reference.py``
reruns the same plans and compares the CSVs byte for byte, apart from the timing column.

The same code can differ in the last bit on another machine (its CPU or the packages its install
resolved), and one near-tie decision then goes the other way: on this project's AMD EPYC machine
without AVX-512 the contacts differed from those of the earlier machines by 1e-17 m, and two
ties went the other way (``gpr``'s hold-out scores of fourteen models equal but for their last bits, and
``gpc:authors_code``'s two mirror-image candidates on the symmetric wedge; README, "Reliability"). So a plan
may have one reference per machine it was made on, ``reference_benchmark_<plan>.<machine>.csv``
beside ``reference_benchmark_<plan>.csv``, and a run must equal one of them.
``python -m tests.reference_benchmark --machine LABEL`` writes this machine's; without
``--machine`` it writes the plain files and removes every machine's, since a change of behaviour
makes them all stale (regenerate each on its machine).
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path
from typing import Any

from tactile_bench.runner import plan, run_benchmark

REPO_ROOT = Path(__file__).resolve().parent.parent
#: Object specs name files relative to the repository root (the plans run there): a run's seed
#: is drawn from its object spec, so an absolute path would give other seeds in another clone.
DATA_DIR = Path("tests/data")
#: The column that holds wall-clock timings, the only one allowed to differ between runs.
TIMING_COLUMNS = ("decision_ms",)

OBJECTS = ("arch", "ridge", "random:3", "random-test:2", str(DATA_DIR / "wedge.obj"))
FIXED_AGENTS = ("random", "grid", "gpr", "gpc", "gpc:authors_code")
CONTACTS = 10

#: name -> (objects, agents, env kwargs): every fixed agent on every kind of object; the oracle
#: (about 0.4 s a decision) on one; contact noise with a random pose.
PLANS: dict[str, tuple[tuple[str, ...], tuple[str, ...], dict[str, Any]]] = {
    "default": (OBJECTS, FIXED_AGENTS, {}),
    "oracle": (("arch",), ("oracle",), {}),
    "noise_pose": (("arch", "random:3"), ("random", "gpr", "gpc"), {"contact_noise_m": 0.001, "random_pose": True}),
}


def reference_path(name: str, machine: str | None = None) -> Path:
    """The reference file of plan ``name``: the plain one, or that of ``machine``."""
    suffix = "" if machine is None else f".{machine}"
    return REPO_ROOT / DATA_DIR / f"reference_benchmark_{name}{suffix}.csv"


def reference_paths(name: str) -> list[Path]:
    """Every committed reference of plan ``name``: the plain one first, then each machine's."""
    machines = sorted((REPO_ROOT / DATA_DIR).glob(f"reference_benchmark_{name}.*.csv"))
    return [reference_path(name), *machines]


def run_plan(name: str, out_dir: Path) -> str:
    """The results CSV of plan ``name`` without its timing columns, as text.

    The plan runs in the repository root, whose relative paths the object specs are.
    """
    objects, agents, env_kwargs = PLANS[name]
    out_dir = Path(out_dir).resolve()
    working_dir = Path.cwd()
    os.chdir(REPO_ROOT)
    try:
        specs = plan(list(objects), list(agents), runs=1, contacts=CONTACTS, base_seed=0, env_kwargs=env_kwargs)
        counts = run_benchmark(specs, out_dir, jobs=1)
    finally:
        os.chdir(working_dir)
    if counts["failed"]:
        raise RuntimeError(f"{counts['failed']} reference run(s) failed; see {out_dir / 'errors.csv'}")
    with (out_dir / "results.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    columns = [column for column in rows[0] if column not in TIMING_COLUMNS]
    text = io.StringIO()
    writer = csv.DictWriter(text, columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def main(out_root: Path, machine: str | None = None) -> None:
    if machine is not None and not re.fullmatch(r"[a-z0-9][a-z0-9-]*", machine):
        raise SystemExit(f"--machine must be lowercase letters, digits and '-' (a file name part), got {machine!r}")
    for name in PLANS:
        text = run_plan(name, out_root / name)
        path = reference_path(name, machine)
        path.write_text(text)
        print(f"wrote {path} ({text.count(chr(10)) - 1} rows)")
        if machine is None:
            for stale in reference_paths(name)[1:]:
                stale.unlink()
                print(f"removed {stale} (stale after a change of behaviour; regenerate it on its machine)")


if __name__ == "__main__":
    import argparse
    import tempfile

    parser = argparse.ArgumentParser(prog="python -m tests.reference_benchmark", description=__doc__)
    parser.add_argument("out_root", nargs="?", help="where the runs go (default: a temporary folder)")
    parser.add_argument("--machine", help="write this machine's references (e.g. amd-epyc-avx2), not the plain ones")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        main(Path(args.out_root) if args.out_root else Path(tmp), args.machine)
