"""Checks of an FMU's model description before anything of the FMU is loaded or instantiated.

An FMU from elsewhere (a user's vehicle FMU, ``[fmus] vehicles``) is untrusted input. The master
sets and reads its variables by value reference and loads its shared library by the name the
model description gives, so the model description is checked first, against what the master
will do with the FMU (:class:`Requirements`, from :mod:`trainbridge.fmus.interface` and the
connections):

* ``modelIdentifier`` is a plain C identifier, and ``binaries/<platform>/<modelIdentifier>.so``
  is a regular file inside the unpacked folder (:func:`library_path`): a name such as
  ``../../x`` would otherwise make fmpy load a library from anywhere;
* every variable the master sets or reads exists, with the causality, variability and type the
  interface gives it; the FMU has as many axles (or slots) as it is connected to;
* no value reference the master uses is shared with another variable.

The functions return :class:`Problem` lists; :func:`raise_first` turns them into one
:class:`FMUCheckError` naming the FMU file, the variable, what was found and what was expected.
"""
from __future__ import annotations

import numbers
import os
import re
import stat
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from trainbridge.fmus.interface import (
    AIRBORNE_SIGNAL,
    BRIDGE_JACOBIAN,
    CONTACT_CODES,
    CONTACT_SIGNAL,
    INTERFACE_VERSION,
    RAIL_SIGNALS,
    VEHICLE_JACOBIAN,
    VERSION_1_INPUTS,
    VERSION_PARAMETER,
    WHEEL_MASS,
    WHEEL_SIGNALS,
    jacobian_names,
    signal_names,
)

from .errors import FMUError, RunFailed

#: A plain C identifier: FMI 2.0 makes ``modelIdentifier`` the library's file name and the prefix
#: of its function names, so nothing else (no ``/``, no ``..``) is a valid one.
IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

#: Largest ``modelDescription.xml`` parsed, bytes (a bridge of 256 slots, with its step Jacobian
#: outputs, needs a few tens of MB); beyond it, parsing alone would take gigabytes of memory.
MAX_MODEL_DESCRIPTION_BYTES = 256 * 1024**2

#: Variabilities accepted for the coupling signals: a discrete signal is sampled at the
#: communication points like a continuous one.
SIGNAL_VARIABILITY = ("continuous", "discrete")
#: Variabilities of a parameter the master sets before initialisation.
PARAMETER_VARIABILITY = ("fixed", "tunable")

# FMI 2.0 value reference spaces: one per base type; an Enumeration is accessed as an Integer.
_VR_SPACE = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}


class Problem(NamedTuple):
    """One mismatch: what is wrong (``"variable 'F[1]' of the vehicle interface"``), what was found, what was expected."""

    subject: str
    found: str
    expected: str


class FMUCheckError(FMUError):
    """An FMU does not pass the checks of its model description; nothing of it was loaded.

    Parameters
    ----------
    fmu : str or Path
        The FMU file.
    subject, found, expected : str
        The first :class:`Problem`.
    instance : str, optional
        The instance it was to serve.
    more : int
        Number of further problems (named in the message as a count only).
    """

    bad_input = True  # exit 2 and nothing written: the user's FMU is at fault, not a computation

    def __init__(self, fmu, subject: str, found: str, expected: str, instance: str = "", more: int = 0,
                 others: Sequence[str] = ()):
        self.fmu, self.subject, self.found, self.expected, self.more = str(fmu), subject, found, expected, more
        self.instance, self.call, self.status, self.step, self.time_s = instance, "check", "rejected", None, None
        self.others = tuple(others)
        self.detail = f"{subject}: found {found}, expected {expected}"
        who = f" (instance '{instance}')" if instance else ""
        listed = "".join(f"; {o}" for o in self.others)
        unlisted = more - len(self.others)
        tail = f" (and {unlisted} more problem{'s' if unlisted > 1 else ''})" if unlisted > 0 else ""
        RunFailed.__init__(self, f"FMU file '{fmu}'{who} is rejected: {self.detail}{listed}{tail}")

    def __reduce__(self):  # picklable, so a failure in a study worker reaches the parent intact
        return (type(self), (self.fmu, self.subject, self.found, self.expected, self.instance, self.more, self.others))


#: Problems named in full in one message; beyond them only their count is given.
LISTED_PROBLEMS = 12


def raise_first(problems: Sequence[Problem], fmu, instance: str = "") -> None:
    """Raise :class:`FMUCheckError` for ``problems``, if any: the first in its fields, the next
    ones (up to :data:`LISTED_PROBLEMS`) in its message, so a user sees every fault at once."""
    if problems:
        p = problems[0]
        others = [f"{q.subject}: found {q.found}, expected {q.expected}" for q in problems[1:LISTED_PROBLEMS]]
        raise FMUCheckError(fmu, p.subject, p.found, p.expected, instance, len(problems) - 1, others)


# ---------------------------------------------------------------------------------- requirements
@dataclass(frozen=True)
class Expected:
    """A variable the master sets or reads: its name and the accepted causalities, variabilities and types."""

    name: str
    causality: tuple[str, ...]
    variability: tuple[str, ...]
    types: tuple[str, ...] = ("Real",)


@dataclass(frozen=True)
class Requirements:
    """What the master needs of one FMU instance.

    Attributes
    ----------
    role : str
        ``"vehicle"`` or ``"bridge"`` (for messages).
    required : tuple of Expected
    optional_outputs : tuple of str
        Real outputs the master uses if the FMU has them all (the step Jacobians); any of them
        present must be a Real output.
    counted : tuple of str
        Indexed signals (``x`` for ``x[1]``, ``x[2]``, ...) that must run from 1 to :attr:`count`.
    count : int
        Axles (vehicle) or slots (bridge) connected.
    at_least : bool
        Whether more than :attr:`count` is fine (a bridge's spare slots carry nothing).
    """

    role: str
    required: tuple[Expected, ...]
    optional_outputs: tuple[str, ...] = ()
    counted: tuple[str, ...] = ()
    count: int = 0
    at_least: bool = False

    @property
    def unit(self) -> str:
        return "slots" if self.role == "bridge" else "axles"


def _signals(bases: Iterable[str], n: int, causality: str) -> list[Expected]:
    return [Expected(name, (causality,), SIGNAL_VARIABILITY) for name in signal_names(tuple(bases), n)]


def value_types(value: Any) -> tuple[str, ...]:
    """FMI types that can take ``value`` without loss: a float only a Real, an int also an Integer."""
    if isinstance(value, bool):
        return ("Boolean",)
    if isinstance(value, numbers.Integral):
        return ("Integer", "Enumeration", "Real")
    if isinstance(value, str):
        return ("String",)
    return ("Real",)


def _parameters(parameters: Mapping[str, Any], signals: Iterable[Expected]) -> list[Expected]:
    """Start values the master sets: parameters, unless they are start values of required inputs."""
    taken = {e.name for e in signals}
    return [Expected(k, ("parameter",), PARAMETER_VARIABILITY, value_types(v)) for k, v in parameters.items()
            if k not in taken]


def vehicle_requirements(n_axles: int, parameters: Mapping[str, Any]) -> Requirements:
    """A vehicle FMU connected by ``n_axles`` axles, with ``parameters`` set by the master.

    Outputs ``x, v, F`` and inputs ``z, zd`` of every axle (:mod:`trainbridge.fmus.interface`),
    exactly ``n_axles`` of each; every bound parameter a ``parameter`` of a type that holds its
    value; the step Jacobians ``dF_dz``, ``dF_dzd`` optional. The declared interface version and
    the optional wheelset masses are checked by :func:`vehicle_interface_problems`.
    """
    signals = _signals(WHEEL_SIGNALS, n_axles, "output") + _signals(RAIL_SIGNALS, n_axles, "input")
    return Requirements("vehicle", tuple(signals + _parameters(parameters, signals)),
                        tuple(jacobian_names(VEHICLE_JACOBIAN, n_axles)), WHEEL_SIGNALS + RAIL_SIGNALS, n_axles)


def bridge_requirements(n_slots: int, responses: Sequence[str], parameters: Mapping[str, Any]) -> Requirements:
    """A bridge FMU of which ``n_slots`` slots are connected, with ``responses`` recorded and
    ``parameters`` (start values of parameters and slot inputs) set by the master.

    Inputs ``x, v, F`` and outputs ``z, zd, Fc`` of every slot, at least ``n_slots`` of each; the
    responses Real outputs; the step Jacobians ``dz_dF``, ``dzd_dF`` optional; with unilateral
    contact (``contact = 1``) the outputs ``airborne`` of every slot.
    """
    airborne = (AIRBORNE_SIGNAL,) if parameters.get("contact", 0) == CONTACT_CODES["unilateral"] else ()
    signals = (_signals(WHEEL_SIGNALS, n_slots, "input")
               + _signals(RAIL_SIGNALS + (CONTACT_SIGNAL,) + airborne, n_slots, "output")
               + [Expected(r, ("output",), SIGNAL_VARIABILITY) for r in responses])
    return Requirements("bridge", tuple(signals + _parameters(parameters, signals)),
                        tuple(jacobian_names(BRIDGE_JACOBIAN, n_slots)),
                        WHEEL_SIGNALS + RAIL_SIGNALS + (CONTACT_SIGNAL,), n_slots, at_least=True)


# ------------------------------------------------------------------------------------- checks
def vehicle_interface_problems(md: Any) -> list[Problem]:
    """What makes a vehicle FMU one of this interface's version beyond its signals.

    * ``interface_version``: an Integer parameter whose start value is :data:`INTERFACE_VERSION`;
    * no input of version 1 (``zdd[i]``: the wheels' accelerations, which version 2 never sets);
    * the optional wheelset masses ``m_w[i]``: if any, Real (calculated) parameters, one per axle.
    """
    by_name = {v.name: v for v in md.modelVariables}
    subject = f"variable '{VERSION_PARAMETER}' of the vehicle interface"
    v = by_name.get(VERSION_PARAMETER)
    out = []
    want = f"an Integer parameter with start {INTERFACE_VERSION} (this master implements interface version {INTERFACE_VERSION})"
    if v is None:
        out.append(Problem(subject, "no such variable", want))
    elif v.type != "Integer" or v.causality != "parameter":
        out.append(Problem(subject, f"a {v.type} {v.causality}", want))
    elif str(v.start) != str(INTERFACE_VERSION):
        out.append(Problem(subject, f"start {v.start!r} (interface version {v.start})", want))
    idx = indexed(by_name, VERSION_1_INPUTS + (WHEEL_MASS, "x"))
    for base in VERSION_1_INPUTS:
        if idx[base]:
            out.append(Problem(f"variable '{base}[{idx[base][0]}]' of the vehicle FMU", "an input of interface version 1 "
                               "(the wheel's acceleration)", f"no {base}[i]: version {INTERFACE_VERSION} carries the "
                               "wheelsets' inertia on the bridge and feeds the vehicles displacement and velocity only"))
    masses = idx[WHEEL_MASS]
    if masses:
        n = len(idx["x"])
        if masses != list(range(1, n + 1)):
            out.append(Problem(f"the wheelset masses of the vehicle interface ({WHEEL_MASS}[i])", _span(WHEEL_MASS, masses),
                               f"none, or {WHEEL_MASS}[1] .. {WHEEL_MASS}[{n}]: one per axle"))
        for i in masses:
            e = Expected(f"{WHEEL_MASS}[{i}]", ("parameter", "calculatedParameter"), ("fixed", "tunable", "constant"))
            out += attribute_problems(by_name[f"{WHEEL_MASS}[{i}]"], e, "vehicle")
    return out


def identifier_problems(md: Any) -> list[Problem]:
    """An FMI 2.0 co-simulation FMU whose ``modelIdentifier`` is a plain C identifier."""
    if getattr(md, "fmiVersion", None) != "2.0":
        return [Problem("fmiVersion", repr(getattr(md, "fmiVersion", None)), "'2.0' (FMI 2.0)")]
    cs = getattr(md, "coSimulation", None)
    if cs is None:
        return [Problem("CoSimulation element", "none", "an FMI 2.0 co-simulation FMU")]
    ident = cs.modelIdentifier
    if not isinstance(ident, str) or IDENTIFIER.fullmatch(ident) is None:
        return [Problem("modelIdentifier", repr(ident), "a plain C identifier (letters, digits and '_', not "
                        "starting with a digit): the file name of its library in binaries/<platform>/")]
    return []


def library_path(folder: Path, model_identifier: str, platform: str, extension: str) -> tuple[Path | None, list[Problem]]:
    """The FMU's shared library ``folder/binaries/<platform>/<model_identifier><extension>``.

    It must be a regular file at exactly that place: no link anywhere on the way (resolving
    it must not change it). ``model_identifier`` must have passed :func:`identifier_problems`.

    Returns
    -------
    (Path or None, list of Problem)
    """
    rel = f"binaries/{platform}/{model_identifier}{extension}"
    if IDENTIFIER.fullmatch(model_identifier) is None:  # never join an unchecked name to a path
        return None, [Problem("modelIdentifier", repr(model_identifier), "a plain C identifier")]
    expected = Path(folder).resolve() / "binaries" / platform / f"{model_identifier}{extension}"
    try:
        real = expected.resolve(strict=True)
        mode = os.lstat(real).st_mode
    except (OSError, RuntimeError):
        return None, [Problem(f"shared library {rel}", "no such file", f"the FMU's library for platform {platform}")]
    if real != expected:
        return None, [Problem(f"shared library {rel}", f"a link to {real}", "a regular file inside the FMU")]
    if not stat.S_ISREG(mode):
        return None, [Problem(f"shared library {rel}", "not a regular file", "a regular file inside the FMU")]
    return expected, []


_INDEXED = re.compile(r"(?P<base>[A-Za-z_][A-Za-z0-9_]*)\[(?P<i>[0-9]+)\]")


def indexed(names: Iterable[str], bases: Sequence[str]) -> dict[str, list[int]]:
    """The indices ``i`` of every ``base[i]`` among ``names``, sorted, for each of ``bases``."""
    wanted = set(bases)
    out: dict[str, list[int]] = {b: [] for b in bases}
    for name in names:
        m = _INDEXED.fullmatch(name)
        if m and m["base"] in wanted:
            out[m["base"]].append(int(m["i"]))
    return {b: sorted(v) for b, v in out.items()}


def _span(base: str, idx: Sequence[int]) -> str:
    if not idx:
        return f"no {base}[i]"
    if list(idx) == list(range(1, len(idx) + 1)):
        return f"{base}[1] .. {base}[{len(idx)}]" if len(idx) > 1 else f"{base}[1]"
    shown = ", ".join(f"{base}[{i}]" for i in idx[:4])
    return shown + (", ..." if len(idx) > 4 else "")


def count_problems(names: Iterable[str], req: Requirements) -> list[Problem]:
    """The FMU has as many axles (slots) as are connected: each counted signal runs from 1 to
    :attr:`Requirements.count` (or, with ``at_least``, to one common number at least that)."""
    if not req.counted:
        return []
    idx = indexed(names, req.counted)
    n = req.count
    out = []
    for base, found in idx.items():
        contiguous = found == list(range(1, len(found) + 1))
        if contiguous and (len(found) == n or (req.at_least and len(found) >= n)):
            continue
        want = f"{base}[1] .. {base}[{n}]" if n > 1 else f"{base}[1]"
        more = " or more" if req.at_least else ""
        unit = req.unit if n != 1 else req.unit[:-1]
        out.append(Problem(f"the {req.unit} of the {req.role} interface ({base}[i])", _span(base, found),
                           f"{want}{more}: the {n} {unit} it is connected to"))
    if not out and req.at_least and len({len(v) for v in idx.values()}) > 1:
        sizes = ", ".join(f"{len(v)} {b}[i]" for b, v in idx.items())
        out.append(Problem(f"the {req.unit} of the {req.role} interface", sizes, "as many of each signal"))
    return out


def _quote(values: Sequence[str]) -> str:
    return " or ".join(repr(v) for v in values)


def attribute_problems(v: Any, e: Expected, role: str) -> list[Problem]:
    """Type, causality and variability of variable ``v`` (fmpy ``ScalarVariable``) against ``e``."""
    subject = f"variable '{e.name}' of the {role} interface"
    out = []
    if v.type not in e.types:
        out.append(Problem(subject, f"type {v.type!r}", f"type {_quote(e.types)}"))
    if v.causality not in e.causality:
        out.append(Problem(subject, f"causality {v.causality!r}", f"causality {_quote(e.causality)}"))
    if v.variability not in e.variability:
        out.append(Problem(subject, f"variability {v.variability!r}", f"variability {_quote(e.variability)}"))
    return out


def alias_problems(variables: Sequence[Any], used: set[str]) -> list[Problem]:
    """Value references shared by two variables where it matters to the master.

    FMI 2.0 allows aliases (one value reference, several names), but the master writes and reads
    by value reference: a reference shared with a variable it uses (``used``), or with an input or
    a parameter (a write to one would change the other), corrupts the coupling. Aliases among
    other variables (a tool's internal ones) are harmless and accepted.
    """
    spaces: dict[tuple[str, int], list[Any]] = defaultdict(list)
    for v in variables:
        spaces[(_VR_SPACE.get(v.type, v.type), v.valueReference)].append(v)
    out = []
    for (space, vr), group in spaces.items():
        if len(group) > 1 and any(v.name in used or v.causality in ("input", "parameter") for v in group):
            names = ", ".join(repr(v.name) for v in group)
            out.append(Problem(f"value reference {vr} ({space})", f"shared by {names}",
                               "a value reference of its own for every variable the master sets or reads"))
    return out


def variable_problems(md: Any, req: Requirements) -> list[Problem]:
    """Every problem of the variables of model description ``md`` against ``req``, most telling first:
    duplicate names, the number of axles (slots), the required variables, the optional ones, aliases."""
    variables = list(md.modelVariables)
    by_name: dict[str, Any] = {}
    out = []
    for v in variables:
        if v.name in by_name:
            out.append(Problem(f"variable {v.name!r}", "two declarations", "one declaration per name"))
        by_name[v.name] = v
    out += count_problems(by_name, req)
    for e in req.required:
        v = by_name.get(e.name)
        if v is None:
            out.append(Problem(f"variable '{e.name}' of the {req.role} interface", "no such variable",
                               f"a {_quote(e.types)} {_quote(e.causality)}"))
        else:
            out += attribute_problems(v, e, req.role)
    present = [n for n in req.optional_outputs if n in by_name]
    for n in present:
        out += attribute_problems(by_name[n], Expected(n, ("output",), SIGNAL_VARIABILITY), req.role)
    used = {e.name for e in req.required} | set(present)
    return out + alias_problems(variables, used)


def description_size_problems(folder: Path) -> list[Problem]:
    """``modelDescription.xml`` is a regular file of at most :data:`MAX_MODEL_DESCRIPTION_BYTES`."""
    path = Path(folder) / "modelDescription.xml"
    try:
        st = os.lstat(path)
    except OSError:
        return [Problem("modelDescription.xml", "no such file", "the FMU's model description")]
    if not stat.S_ISREG(st.st_mode):
        return [Problem("modelDescription.xml", "not a regular file", "a regular file")]
    if st.st_size > MAX_MODEL_DESCRIPTION_BYTES:
        return [Problem("modelDescription.xml", f"{st.st_size} bytes", f"at most {MAX_MODEL_DESCRIPTION_BYTES} bytes")]
    return []
