"""The scenario schema's vocabulary and primitives: name lists and a validating table reader.

Every problem is one :class:`~trainbridge.orchestrator.errors.ScenarioError` naming the key
path, the value and what was expected. :mod:`.scenario` validates a whole scenario with these,
:mod:`.study_schema` its ``[study]`` table.
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

from trainbridge.models import integrators
from trainbridge.models.bridge import modal_bridge
from trainbridge.models.contact import laws as contact
from trainbridge.models.eurocode import hslm
from trainbridge.models.presets import vehicle_specs
from trainbridge.models.track import registry as track
from trainbridge.models.vehicles import registry as vehicles

from . import coupling
from .errors import ScenarioError

# Names that the registries building the objects define are taken from them, in registry order
# (the order of the messages), so that the schema accepts exactly what can be built.
BRIDGE_PRESETS = ("paper", "simple_beam", "continuous_beam", "cable_stayed")
TRAIN_PRESETS = ("paper", "locomotive")
HSLM_PRESETS = hslm.HSLM_PRESETS  # EN 1991-2 Annex E, as moving forces or masses
HSLM_MODELS = hslm.HSLM_MODELS
TRAIN_MODELS = tuple(vehicles.CAR_MODELS)
VEHICLE_MODELS = tuple(vehicles.VEHICLE_MODELS)
CAR_PRESETS = tuple(vehicle_specs.PAPER_CARS)
CAR_KEYS = ("m_v", "I_v", "m_f", "I_f", "m_w", "k_1", "c_1", "k_2", "c_2", "l_1", "l_2", "l_3")
IRREGULARITY_KINDS = tuple(track.IRREGULARITIES)
PSD_SPECTRA = tuple(track.SPECTRA)
INTERPOLATIONS = track.INTERPOLATIONS
METHODS = ("coupled", "iterative", "explicit")
INTEGRATORS = tuple(integrators.INTEGRATORS)
REDUCTIONS = tuple(modal_bridge.REDUCTIONS)
CONTACTS = contact.CONTACT_LAWS
# Only the iterating schemes: the explicit pass is chosen by method = "explicit".
SCHEMES = tuple(name for name, cls in coupling.SCHEMES.items() if cls.implicit)
ACCELERATIONS = tuple(coupling.ACCELERATIONS)
MAX_SPEED_KMH = 500.0
#: Longest name (scenario, output point, study group): names become file names, CSV headers and titles.
MAX_NAME_LENGTH = 120


# ----------------------------------------------------------------------------- primitives
class Table:
    """A TOML table being validated: tracks which keys were read so unknown keys are errors."""

    def __init__(self, data: Any, path: str):
        if not isinstance(data, Mapping):
            raise ScenarioError(path or "<root>", data, "a table")
        self.data, self.path, self.seen = dict(data), path, set()

    def _p(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def _missing(self, key: str, expected: str) -> ScenarioError:
        """The error for a required ``key`` that is absent: a key typed for it (``speed_kph`` for
        ``speed_kmh``) is named as the unknown key it is, with ``key`` suggested."""
        typed = difflib.get_close_matches(key, [k for k in self.data if k not in self.seen and k != key], n=1,
                                          cutoff=0.6)
        if typed:
            return ScenarioError(self._p(typed[0]), self.data[typed[0]], f"a key of this table (unknown key; did "
                                                                         f"you mean '{key}'?)")
        return ScenarioError(self._p(key), "<missing>", expected)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        self.seen.add(key)
        return self.data.get(key, default)

    def number(self, key: str, default: Any = ..., *, low: float | None = None, high: float | None = None,
               low_open: bool = False, unit: str = "") -> float | None:
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self._missing(key, f"a number{_u(unit)} (required)")
            return default
        v = self.data[key]
        return _check_number(self._p(key), v, low, high, low_open, unit)

    def integer(self, key: str, default: Any = ..., *, low: int | None = None, high: int | None = None) -> int | None:
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self._missing(key, "an integer (required)")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(self._p(key), v, "an integer")
        if (low is not None and v < low) or (high is not None and v > high):
            raise ScenarioError(self._p(key), v, f"an integer in {_range(low, high)}")
        return v

    def choice(self, key: str, options: tuple[Any, ...], default: Any = ...) -> Any:
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self._missing(key, f"one of {list(options)} (required)")
            return default
        v = self.data[key]
        if isinstance(v, bool) or v not in options or type(v) is not type(options[0]):
            raise ScenarioError(self._p(key), v, f"one of {list(options)}")
        return v

    def string(self, key: str, default: Any = ..., *, max_length: int = MAX_NAME_LENGTH, path: bool = False) -> str | None:
        """A non-empty string of at most ``max_length`` characters.

        Names (the default) become file names, CSV headers and plot titles: no control
        characters. A ``path`` may be up to 4096 characters and may hold anything but NUL.
        """
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self._missing(key, "a string (required)")
            return default
        v = self.data[key]
        if not isinstance(v, str) or not v.strip():
            raise ScenarioError(self._p(key), v, "a non-empty string")
        limit = 4096 if path else max_length
        if len(v) > limit:
            raise ScenarioError(self._p(key), v, f"at most {limit} characters (got {len(v)})")
        if "\0" in v or (not path and any(ord(c) < 32 or ord(c) == 127 for c in v)):
            raise ScenarioError(self._p(key), v, "a string without control characters (newlines, tabs, NUL)")
        return v

    def boolean(self, key: str, default: bool) -> bool:
        self.seen.add(key)
        v = self.data.get(key, default)
        if not isinstance(v, bool):
            raise ScenarioError(self._p(key), v, "true or false")
        return v

    def table(self, key: str, required: bool = False) -> "Table":
        self.seen.add(key)
        if key not in self.data:
            if required:
                raise self._missing(key, "a table (required)")
            return Table({}, self._p(key))
        return Table(self.data[key], self._p(key))

    def number_list(self, key: str, default: Any = ..., *, length: int | None = None, low: float | None = None,
                    high: float | None = None, low_open: bool = False, unit: str = "", min_length: int = 1) -> list[float] | None:
        self.seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self._missing(key, f"a list of numbers{_u(unit)} (required)")
            return default
        v = self.data[key]
        if not isinstance(v, list) or (length is not None and len(v) != length) or len(v) < min_length:
            n = f"{length}" if length is not None else f"at least {min_length}"
            raise ScenarioError(self._p(key), v, f"a list of {n} numbers{_u(unit)}")
        return [_check_number(f"{self._p(key)}[{k}]", x, low, high, low_open, unit) for k, x in enumerate(v)]

    def known(self, *keys: str) -> None:
        """Declare keys this table accepts though they were not read (the other forms of a choice),
        for :meth:`done`'s message and its suggestion."""
        self.seen.update(keys)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            # a mistyped key first: its nearest known key is the suggestion
            near = {k: difflib.get_close_matches(k, sorted(self.seen), n=1, cutoff=0.6) for k in unknown}
            first = next((k for k in unknown if near[k]), unknown[0])
            hint = f"did you mean '{near[first][0]}'? " if near[first] else ""
            raise ScenarioError(self._p(first), self.data[first],
                                f"a key of this table (unknown key; {hint}known keys: {sorted(self.seen)})")


def _u(unit: str) -> str:
    return f" ({unit})" if unit else ""


def _range(low, high, low_open=False) -> str:
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high is None else ']'}"


def _check_number(path: str, v: Any, low, high, low_open, unit) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(path, v, f"a number{_u(unit)}")
    try:
        v = float(v)
    except OverflowError:  # a TOML integer of hundreds of digits
        raise ScenarioError(path, f"<an integer of about {int(abs(v).bit_length() * 0.30103) + 1} digits>", f"a finite number{_u(unit)}") from None
    if not math.isfinite(v):
        raise ScenarioError(path, v, f"a finite number{_u(unit)}")
    bad_low = low is not None and (v <= low if low_open else v < low)
    bad_high = high is not None and v > high
    if bad_low or bad_high:
        what = "a positive number" if (low == 0 and low_open and high is None) else f"a number in {_range(low, high, low_open)}"
        raise ScenarioError(path, v, f"{what}{_u(unit)}")
    return v
