"""Option checks shared by the coupling classes.

Every message names the owner and the option key, the expected value and the value given, so
that a bad option in a scenario or a script can be found without a traceback.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def _require_real(owner: str, key: str, value: Any, *, minimum: float | None = None,
                  strict: bool = True) -> float:
    """Return ``value`` as float after checking it is a finite number (> or >= minimum)."""
    bound = "" if minimum is None else f" {'>' if strict else '>='} {minimum:g}"
    expected = f"a finite number{bound}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{owner} option '{key}' must be {expected}; got {value!r}")
    v = float(value)
    ok = math.isfinite(v)
    if ok and minimum is not None:
        ok = v > minimum if strict else v >= minimum
    if not ok:
        raise ValueError(f"{owner} option '{key}' must be {expected}; got {value!r}")
    return v


def _require_int(owner: str, key: str, value: Any, *, minimum: int) -> int:
    """Return ``value`` as int after checking it is an integer >= ``minimum``."""
    if (isinstance(value, bool) or not isinstance(value, (int, np.integer))
            or value < minimum):
        raise ValueError(
            f"{owner} option '{key}' must be an integer >= {minimum}; got {value!r}"
        )
    return int(value)


def _require_choice(owner: str, key: str, value: Any, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ValueError(
            f"{owner} option '{key}' must be one of {', '.join(map(repr, choices))}; "
            f"got {value!r}"
        )
    return value


def _resolve(registry: Mapping[str, type], value: Any, base: type, key: str) -> type:
    """Resolve a registry name or a class (like ``solve_ivp(method=...)``)."""
    if isinstance(value, type) and issubclass(value, base):
        return value
    if isinstance(value, str) and value in registry:
        return registry[value]
    raise ValueError(
        f"coupling option '{key}' = {value!r} is unknown; expected one of "
        f"{', '.join(map(repr, registry))} or a subclass of {base.__name__}"
    )


def _registry_name(registry: Mapping[str, type], value: str | type) -> str:
    """The registry key of ``value`` (a key or a registered class), else the class name."""
    if isinstance(value, str):
        return value
    for key, cls in registry.items():
        if cls is value:
            return key
    return value.__name__
