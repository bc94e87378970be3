"""Behaviour is pinned: a small benchmark must reproduce the committed reference CSVs byte for byte
(apart from the timing column, and the RMSE columns to a relative 1e-9). A refactor that changes any
contact, waypoint or RMSE fails here; a change meant to alter behaviour regenerates them with
``python -m tests.reference_benchmark``."""

import csv
import math

import pytest

from tests.reference_benchmark import PLANS, reference_path, run_plan

#: The RMSE columns compare to this relative tolerance, every other column byte for byte: an RMSE
#: sums the surface over the query grid, and the surface itself sums each query's natural-neighbour
#: weights over its triangles, in the order the triangulation lists them. Another order (Bowyer-
#: Watson insertion against a qhull rebuild) moves the last bits, not the contacts.
RMSE_COLUMNS = ("rmse_mm", "start_rmse_mm")
RMSE_RELATIVE_TOLERANCE = 1e-9


def _same(column: str, actual: str, expected: str) -> bool:
    if column in RMSE_COLUMNS and actual != expected:
        return math.isclose(float(actual), float(expected), rel_tol=RMSE_RELATIVE_TOLERANCE, abs_tol=0.0)
    return actual == expected


@pytest.mark.parametrize("name", list(PLANS))
def test_benchmark_matches_committed_reference(name, tmp_path):
    expected = list(csv.reader(reference_path(name).read_text().splitlines()))
    actual = list(csv.reader(run_plan(name, tmp_path).splitlines()))
    header = expected[0]
    assert actual[0] == header, "the results columns changed"
    differing = [
        i
        for i, (a, e) in enumerate(zip(actual, expected, strict=False))
        if len(a) != len(e) or not all(_same(column, x, y) for column, x, y in zip(header, a, e, strict=True))
    ]
    first = (
        f"; first at line {differing[0] + 1}:\n  got      {','.join(actual[differing[0]])}\n"
        f"  expected {','.join(expected[differing[0]])}"
        if differing
        else ""
    )
    assert len(actual) == len(expected) and not differing, (
        f"{len(differing)} of {len(expected)} lines differ, {len(actual)} lines instead of {len(expected)}{first}"
    )
