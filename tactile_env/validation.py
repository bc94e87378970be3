"""Argument checks shared by every part of the project, so that one kind of mistake always
gets one kind of message: what was wrong, and what is allowed.

Each check returns the value it accepted (an ``int`` or ``float`` of the builtin type, so that a
numpy scalar does not leak into reprs, hashes or saved configs) and raises ``ValueError`` or
``TypeError`` otherwise. ``name`` says which argument, as the caller would write it.
"""

from __future__ import annotations

import argparse
import math
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np


def check_integer(name: str, value: Any, minimum: int | None = None, maximum: int | None = None) -> int:
    """``value`` as an int, if it is an integer (not a bool) in [minimum, maximum].

    Args:
        name: the argument's name, as the caller would write it.
        value: the value given.
        minimum: the smallest allowed; None for no bound.
        maximum: the largest allowed; None for no bound.

    Returns:
        The value as a builtin int.

    Raises:
        ValueError: it is not an integer in range.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be {_integer_range(minimum, maximum)}, got {value!r}")
    integer = int(value)  # exact for any Integral, and comparable with the int bounds
    if (minimum is not None and integer < minimum) or (maximum is not None and integer > maximum):
        raise ValueError(f"{name} must be {_integer_range(minimum, maximum)}, got {value!r}")
    return integer


def check_number(
    name: str,
    value: Any,
    minimum: float | None = None,
    *,
    strictly_positive: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a float, if it is a finite real number (not a bool) in range.

    Args:
        name: the argument's name, as the caller would write it.
        value: the value given.
        minimum: the smallest allowed; None for no bound.
        strictly_positive: the value must be > 0.
        unit: the unit named in the message (e.g. "m"); "" for none.

    Returns:
        The value as a builtin float.

    Raises:
        ValueError: it is not a finite number in range.
    """
    bound = "> 0" if strictly_positive else (f">= {minimum}" if minimum is not None else "")
    wanted = " ".join(part for part in ("a finite number", bound, f"[{unit}]" if unit else "") if part)
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be {wanted}, got {value!r}")
    if (strictly_positive and value <= 0) or (minimum is not None and value < minimum):
        raise ValueError(f"{name} must be {wanted}, got {value!r}")
    return float(value)


def check_bool(name: str, value: Any) -> bool:
    """``value`` if it is a bool (numpy's included).

    Args:
        name: the argument's name, as the caller would write it.
        value: the value given.

    Returns:
        The value as a builtin bool.

    Raises:
        TypeError: it is not a bool, since 0/1 or "False" are mistakes.
    """
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_choice(name: str, value: Any, allowed: Any) -> Any:
    """``value`` if it is one of ``allowed``.

    Args:
        name: the argument's name, as the caller would write it.
        value: the value given.
        allowed: the allowed values (any iterable; a mapping's keys).

    Returns:
        The value.

    Raises:
        ValueError: it is not allowed; the message lists the allowed values.
    """
    allowed = tuple(allowed)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def integer_argument(minimum: int | None = None, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` for integers in [minimum, maximum]; a bad value is a usage error.

    Args:
        minimum: the smallest allowed; None for no bound.
        maximum: the largest allowed; None for no bound.

    Returns:
        The parser of one argument, which raises ``argparse.ArgumentTypeError`` on a bad value.
    """

    def parse(text: str) -> int:
        # Step counts are often written 1e5 or 100_000: a float literal is taken if it is a whole number.
        try:
            value = int(text)
        except ValueError:
            try:
                number = float(text)
            except ValueError:
                number = math.nan
            if not number.is_integer():
                raise argparse.ArgumentTypeError(f"must be {_integer_range(minimum, maximum)}, got {text!r}") from None
            value = int(number)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"must be {_integer_range(minimum, maximum)}, got {text!r}")
        return value

    parse.__name__ = "integer"  # argparse names the type in its messages
    return parse


def _integer_range(minimum: int | None, maximum: int | None) -> str:
    if minimum is not None and maximum is not None:
        return f"an integer in [{minimum}, {maximum}]"
    if minimum is not None:
        return "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
    if maximum is not None:
        return f"an integer <= {maximum}"
    return "an integer"
