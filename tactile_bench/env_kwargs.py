"""``--env-kwargs KEY=VALUE ...``: environment arguments from the command line, read as literals only."""

from __future__ import annotations

import ast
from collections.abc import Sequence
from typing import Any

#: The env arguments that the command sets itself, each with the option that sets it.
RESERVED: dict[str, str] = {
    "object": "--objects (run: --object)",
    "max_contacts": "--contacts",
    "render_mode": "run --video (rgb_array; the benchmark renders nothing)",
}


def parse_env_kwargs(items: Sequence[str]) -> dict[str, Any]:
    """``["contact_noise_m=0.001", "contact_report=fingertip"]`` -> ``{"contact_noise_m": 0.001, ...}``.

    A value is a Python literal (number, bool, None, string in quotes, tuple, list, dict) read by
    ``ast.literal_eval``, which runs no code; a bare word that is not a literal is taken as a
    string (``contact_report=fingertip``).

    Args:
        items: the ``KEY=VALUE`` items of the command line.

    Returns:
        The env arguments by name.

    Raises:
        ValueError: an item is not ``KEY=VALUE``, names a :data:`RESERVED` argument or one
            already given, or its value is neither a literal nor a bare word; the message names it.
    """
    kwargs: dict[str, Any] = {}
    for item in items:
        key, equals, text = item.partition("=")
        key = key.strip()
        if not equals or not key.isidentifier():
            raise ValueError(f"--env-kwargs takes KEY=VALUE items with KEY an argument name, got {item!r}")
        if key in RESERVED:
            raise ValueError(
                f"--env-kwargs: {key} is set by {RESERVED[key]}, not here (allowed: any other env argument)"
            )
        if key in kwargs:
            raise ValueError(f"--env-kwargs: {key} is given twice")
        try:
            kwargs[key] = ast.literal_eval(text.strip())
        except (ValueError, SyntaxError):
            if not text.strip().replace("-", "_").isidentifier():
                raise ValueError(
                    f"--env-kwargs: the value of {key} must be a Python literal or a bare word, got {text!r}"
                ) from None
            kwargs[key] = text.strip()
    return kwargs
