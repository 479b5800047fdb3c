"""Validation of method parameters, shared by every method family.

Each helper returns the validated value or raises a ValueError that names the parameter
and, for choices, lists the valid options.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def check_choice(param: str, value: object, options: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``options``, else raise ValueError listing them."""
    if value not in options:
        raise ValueError(f"{param}={value!r} is not valid; choose one of {list(options)}")
    return str(value)


def check_positive(param: str, value: object, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float if it is a finite number > 0 (or >= 0), else raise."""
    try:
        x = float(value)  # type: ignore[arg-type]  # checked by the except clause
    except (TypeError, ValueError):
        raise ValueError(f"{param}={value!r} must be a number") from None
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{param}={value!r} must be a finite number {bound}")
    return x


def check_positive_int(param: str, value: object) -> int:
    """Return ``value`` as an int if it is >= 1 (an iteration limit), else raise."""
    try:
        k = int(value)  # type: ignore[call-overload]  # checked by the except clause
    except (TypeError, ValueError):
        raise ValueError(f"{param} must be a positive integer, got {value!r}") from None
    if k < 1:
        raise ValueError(f"{param} must be a positive integer, got {value!r}")
    return k
