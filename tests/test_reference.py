"""Behaviour is pinned: a small benchmark must reproduce the committed reference CSVs byte for byte
(apart from the timing column, and the RMSE columns to a relative 1e-9). A refactor that changes any
contact, waypoint or RMSE fails here; a change meant to alter behaviour regenerates them with
``python -m tests.reference_benchmark``. A plan may hold one reference per machine it was made on
(the same code differs in the last bit between machines; ``tests/reference_benchmark.py``), and a
run must equal one of them."""

import csv
import math

import pytest

from tests.reference_benchmark import PLANS, reference_path, reference_paths, run_plan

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


def _difference(actual: list[list[str]], expected: list[list[str]]) -> str | None:
    """None where the results equal the reference (timings aside, RMSEs to the tolerance), else what differs."""
    header = expected[0]
    if actual[0] != header:
        return "the results columns changed"
    differing = [
        i
        for i, (a, e) in enumerate(zip(actual, expected, strict=False))
        if len(a) != len(e) or not all(_same(column, x, y) for column, x, y in zip(header, a, e, strict=True))
    ]
    if len(actual) == len(expected) and not differing:
        return None
    first = (
        f"; first at line {differing[0] + 1}:\n  got      {','.join(actual[differing[0]])}\n"
        f"  expected {','.join(expected[differing[0]])}"
        if differing
        else ""
    )
    return f"{len(differing)} of {len(expected)} lines differ, {len(actual)} lines instead of {len(expected)}{first}"


def _rows(text: str) -> list[list[str]]:
    return list(csv.reader(text.splitlines()))


@pytest.mark.parametrize("name", list(PLANS))
def test_benchmark_matches_committed_reference(name, tmp_path):
    """The run equals one of the plan's references: the plain one or one machine's."""
    actual = _rows(run_plan(name, tmp_path))
    differences = []
    for path in reference_paths(name):
        difference = _difference(actual, _rows(path.read_text()))
        if difference is None:
            return
        differences.append(f"{path.name}: {difference}")
    pytest.fail("the run equals none of the committed references:\n" + "\n".join(differences))


def test_a_changed_contact_or_row_count_is_a_difference():
    reference = _rows(reference_path("oracle").read_text())
    assert _difference(reference, reference) is None
    x = reference[0].index("x")
    changed = [row[:] for row in reference]
    changed[3][x] = repr(float(changed[3][x]) + 1e-17)
    difference = _difference(changed, reference)
    assert difference is not None and "1 of 11 lines differ" in difference and "first at line 4" in difference
    assert "10 lines instead of 11" in (_difference(reference[:-1], reference) or "")
    rmse = reference[0].index("rmse_mm")
    within = [row[:] for row in reference]
    within[3][rmse] = repr(float(within[3][rmse]) * (1.0 + 1e-12))
    assert _difference(within, reference) is None


def test_every_plan_has_its_plain_reference_first():
    for name in PLANS:
        paths = reference_paths(name)
        assert paths[0] == reference_path(name) and paths[0].exists()
        assert all(path.name.startswith(f"reference_benchmark_{name}.") for path in paths[1:])
