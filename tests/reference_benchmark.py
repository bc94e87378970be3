"""A small benchmark whose results are committed, so that a refactor can prove it changed nothing.

``python -m tests.reference_benchmark`` rewrites the reference files in ``tests/data/``; do that
only when a change of behaviour is intended, and say so in the commit. ``tests/test_reference.py``
reruns the same plans and compares the CSVs byte for byte, apart from the timing column.
"""

from __future__ import annotations

import csv
import io
import os
import sys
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


def reference_path(name: str) -> Path:
    return REPO_ROOT / DATA_DIR / f"reference_benchmark_{name}.csv"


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


def main(out_root: Path) -> None:
    for name in PLANS:
        text = run_plan(name, out_root / name)
        reference_path(name).write_text(text)
        print(f"wrote {reference_path(name)} ({text.count(chr(10)) - 1} rows)")


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tmp))
