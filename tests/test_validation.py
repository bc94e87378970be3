"""The shared argument checks: what each accepts, returns and refuses, and what it says."""

import argparse

import numpy as np
import pytest

from tactile_env.validation import check_bool, check_choice, check_integer, check_number, integer_argument


def test_check_integer_accepts_integers_in_range_as_builtin_int() -> None:
    assert check_integer("n", np.int64(3), 1) == 3
    assert type(check_integer("n", np.int64(3), 1)) is int
    assert check_integer("n", 10, 0, 10) == 10


@pytest.mark.parametrize("value", [True, 2.0, "3", None, 0, 11])
def test_check_integer_refuses_non_integers_and_out_of_range(value) -> None:
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, 10\], got"):
        check_integer("n", value, 1, 10)


def test_check_integer_messages_name_the_bound() -> None:
    with pytest.raises(ValueError, match="must be a positive integer, got 0"):
        check_integer("runs", 0, 1)
    with pytest.raises(ValueError, match="must be an integer >= 0, got -1"):
        check_integer("seed", -1, 0)


def test_check_number() -> None:
    assert check_number("noise_m", np.float32(0.5), 0.0) == 0.5
    assert type(check_number("noise_m", np.float32(0.5), 0.0)) is float
    for bad in (float("nan"), float("inf"), True, "1", -0.1):
        with pytest.raises(ValueError, match=r"noise_m must be a finite number >= 0.0 \[m\]"):
            check_number("noise_m", bad, 0.0, unit="m")
    with pytest.raises(ValueError, match="scale must be a finite number > 0, got 0"):
        check_number("scale", 0, strictly_positive=True)


def test_check_bool_and_choice() -> None:
    assert check_bool("flag", np.bool_(True)) is True
    for bad in (0, 1, "False", None):
        with pytest.raises(TypeError, match="flag must be True or False"):
            check_bool("flag", bad)
    assert check_choice("mode", "a", ("a", "b")) == "a"
    with pytest.raises(ValueError, match="mode must be one of 'a', 'b', got 'c'"):
        check_choice("mode", "c", ("a", "b"))


def test_integer_argument_reads_step_counts_as_people_write_them() -> None:
    parse = integer_argument(1)
    assert parse("1e5") == 100_000
    assert parse("100_000") == 100_000
    assert parse("12345678901234567890") == 12345678901234567890  # no detour through a float
    for bad in ("2.5", "0", "x", "inf", "nan", "-1e3"):
        with pytest.raises(argparse.ArgumentTypeError, match=f"must be a positive integer, got '{bad}'"):
            parse(bad)
    assert integer_argument(0, 3)("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match=r"an integer in \[0, 3\]"):
        integer_argument(0, 3)("4")
