"""Argument checks shared by the model constructors: one :class:`ModelInputError` naming the argument."""
from __future__ import annotations

import math
from typing import Any


class ModelInputError(ValueError):
    """A model was given invalid data (a mass < 0, a non-finite length): the input's fault.

    A ``ValueError``, so callers that catch those keep working; the orchestrator tells it from a
    failed computation by its class (bad input, exit code 2).
    """


def real(name: str, value: Any) -> float:
    """Return ``value`` as a finite float or raise ``ValueError`` naming ``name``."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name} = {value!r}: expected a finite real number") from None
    if not math.isfinite(out):
        raise ModelInputError(f"{name} = {value!r}: expected a finite real number")
    return out


def positive(name: str, value: Any) -> float:
    """A finite number > 0."""
    out = real(name, value)
    if out <= 0.0:
        raise ModelInputError(f"{name} = {value!r}: expected a number > 0")
    return out


def nonnegative(name: str, value: Any) -> float:
    """A finite number >= 0."""
    out = real(name, value)
    if out < 0.0:
        raise ModelInputError(f"{name} = {value!r}: expected a number >= 0")
    return out
