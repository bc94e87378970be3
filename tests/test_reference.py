"""Behaviour is pinned: a small benchmark must reproduce the committed reference CSVs byte for byte
(apart from the timing column). A refactor that changes any contact, waypoint or RMSE fails here;
a change meant to alter behaviour regenerates them with ``python -m tests.reference_benchmark``."""

import pytest

from tests.reference_benchmark import PLANS, reference_path, run_plan


@pytest.mark.parametrize("name", list(PLANS))
def test_benchmark_matches_committed_reference(name, tmp_path):
    expected = reference_path(name).read_text().splitlines()
    actual = run_plan(name, tmp_path).splitlines()
    assert actual[0] == expected[0], "the results columns changed"
    differing = [i for i, (a, e) in enumerate(zip(actual, expected, strict=False)) if a != e]
    first = (
        f"; first at line {differing[0] + 1}:\n  got      {actual[differing[0]]}\n  expected {expected[differing[0]]}"
        if differing
        else ""
    )
    assert len(actual) == len(expected) and not differing, (
        f"{len(differing)} of {len(expected)} lines differ, {len(actual)} lines instead of {len(expected)}{first}"
    )
