"""Vehicle FMUs that describe themselves: what the master reads from a user's FMU before a run.

A user's vehicle FMU needs only the coupling interface (:mod:`trainbridge.fmus.interface`:
``x[i], v[i], F[i]`` out, ``z[i], zd[i]`` in, ``x0, speed, dt`` and ``interface_version``) plus
what it declares. Before anything is computed the master instantiates it once
(:func:`describe`), with the scenario's parameter values, the wheels at rest (``z = zd = 0``)
and the leading axle at a probe position, and reads at t = 0:

* the axle count, from its arrays;
* the axle positions ``x[i]`` (so the offsets behind the leading axle) and speeds ``v[i]``:
  the leading axle must start at ``x0`` and every axle move at ``speed``;
* the static loads ``F[i]`` (compression positive, each wheelset's weight included), which set
  R_s of eq. (31);
* the wheelset masses ``m_w[i]`` if it declares them (else massless wheelsets, logged).

Every problem found (in the model description, then in these values) is reported at once in one
:class:`~.fmu_checks.FMUCheckError` naming the FMU, the instance and each variable.
"""
from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from trainbridge.fmus.interface import RAIL_SIGNALS, WHEEL_MASS, WHEEL_SIGNALS

from .archive import UNPACKED
from .errors import FMUError
from .fmpy_slave import FmpySlave, check_unpacked
from .fmu_checks import (
    Problem,
    indexed,
    raise_first,
    variable_problems,
    vehicle_interface_problems,
    vehicle_requirements,
)

log = logging.getLogger(__name__)

#: Where the leading axle is put when an FMU is described, m: not 0, so an FMU that ignores
#: ``x0`` is caught.
PROBE_X0 = 10.0
#: Relative tolerance of the positions and speeds an FMU reports against those the master set.
KINEMATICS_RTOL = 1e-9
#: Relative tolerance of a static load the scenario states against the FMU's (of the largest load).
LOAD_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class VehicleFacts:
    """What a vehicle FMU reports of itself at t = 0.

    Attributes
    ----------
    fmu : str
        The FMU file.
    offsets : ndarray, shape (na,)
        Distance of each axle behind the leading one, m.
    static_loads : ndarray, shape (na,)
        ``F[i]`` at rest, N (compression positive, the wheelsets' weight included).
    wheel_masses : ndarray or None
        ``m_w[i]``, kg; None if the FMU declares none.
    declared : frozenset of str
        The names of its parameters.
    bound : dict
        The parameter values the master sets (those it declares, the master's own included).
    """

    fmu: str
    offsets: np.ndarray
    static_loads: np.ndarray
    wheel_masses: np.ndarray | None
    declared: frozenset[str]
    bound: dict[str, Any]

    @property
    def n_axles(self) -> int:
        return int(self.offsets.size)


_FACTS: dict[tuple, VehicleFacts] = {}


def _key(fmu: str, parameters: Mapping[str, Any], speed: float, dt: float, declared_only: bool) -> tuple:
    st = os.stat(fmu)
    return (fmu, st.st_size, st.st_mtime_ns, st.st_ino, tuple(sorted(parameters.items())), speed, dt, declared_only)


def describe(fmu: str, parameters: Mapping[str, Any], speed: float, dt: float, instance: str = "vehicle",
             declared_only: bool = False, n_axles: int | None = None) -> VehicleFacts:
    """Instantiate a vehicle FMU once and read what it reports of itself (see the module docstring).

    Parameters
    ----------
    fmu : str
        The FMU file.
    parameters : mapping
        Its model parameter values (not ``x0``, ``speed``, ``dt``, which are set here).
    speed : float
        Train speed, m/s.
    dt : float
        Communication step, s.
    instance : str
        Its instance name, for messages.
    declared_only : bool
        Bind only the ``parameters`` the FMU declares (an FMU standing in for a shipped model
        type need not have them all); otherwise each must exist.
    n_axles : int, optional
        The axles it is connected to (an FMU standing in for a shipped model type has that
        type's); default the count of its ``x[i]``.

    Raises
    ------
    FMUCheckError
        Every problem of its model description, or of the values it reports, in one message.
    FMUError
        It cannot be unpacked, loaded or initialised.
    """
    key = _key(fmu, parameters, speed, dt, declared_only) + (n_axles,)
    if key in _FACTS:
        return _FACTS[key]
    with UNPACKED.lease() as lease:
        try:
            folder = lease.unpack(fmu)
        except Exception as exc:  # an unsafe or oversized archive, an unreadable file: the file's fault
            raise FMUError(instance, "load", "rejected", detail=f"FMU file '{fmu}': {exc}", bad_input=True) from None
        checked = check_unpacked(fmu, folder, instance)
        md = checked.md
        declared = frozenset(v.name for v in md.modelVariables if v.causality in ("parameter", "calculatedParameter"))
        given = dict(parameters)
        if declared_only:
            unbound = sorted(set(given) - declared)
            if unbound:
                log.info("vehicle FMU %s (instance %s) declares no parameters %s: not bound", fmu, instance, unbound)
            given = {k: v for k, v in given.items() if k in declared}
        bound = {**given, "x0": PROBE_X0, "speed": float(speed), "dt": float(dt)}
        counts = {b: len(i) for b, i in indexed((v.name for v in md.modelVariables), WHEEL_SIGNALS + RAIL_SIGNALS).items()}
        n = counts["x"] if n_axles is None else n_axles
        if n_axles is None and len(set(counts.values())) > 1 and min(counts.values()) > 0:  # one fault, not one per variable
            problems = [array_problem(counts)] + vehicle_interface_problems(md)
        else:
            problems = variable_problems(md, vehicle_requirements(max(n, 1), bound)) + vehicle_interface_problems(md)
        raise_first(problems, fmu, instance)
        facts = _read(checked, bound, n, instance)
    bound.pop("x0")
    out = VehicleFacts(fmu=str(fmu), offsets=PROBE_X0 - facts["x"], static_loads=facts["F"],
                       wheel_masses=facts.get(WHEEL_MASS), declared=declared, bound=bound)
    if out.wheel_masses is None:
        log.info("vehicle FMU %s (instance %s) declares no wheelset masses m_w[i]: its wheelsets are massless", fmu, instance)
    _FACTS[key] = out
    return out


def array_problem(counts: Mapping[str, int]) -> Problem:
    """The coupling arrays of a vehicle FMU differ in length (``counts``: entries of each, by base name)."""
    most = max(counts, key=lambda b: counts[b])
    shown = ", ".join(f"{n} {b}[i]" for b, n in counts.items())
    return Problem(f"the arrays {', '.join(f'{b}[i]' for b in counts)} of the vehicle interface",
                   f"{shown} (up to {most}[{counts[most]}])", "as many of each: one per axle")


def _read(checked, bound: dict[str, Any], n: int, instance: str) -> dict[str, np.ndarray]:
    """Start the FMU with ``bound`` and the wheels at rest; return ``x, v, F`` (and ``m_w``) at t = 0, checked."""
    slave = FmpySlave(instance, checked, bound)
    names = {b: [f"{b}[{i}]" for i in range(1, n + 1)] for b in WHEEL_SIGNALS + RAIL_SIGNALS}
    if f"{WHEEL_MASS}[1]" in slave.vars:
        names[WHEEL_MASS] = [f"{WHEEL_MASS}[{i}]" for i in range(1, n + 1)]
    try:
        try:
            slave.start(0.0)
        except FMUError as exc:  # the user's model fails with the scenario's values: the file's fault
            exc.bad_input = True
            raise
        for b in RAIL_SIGNALS:
            slave.set_real(slave.vr(names[b]), np.zeros(n))
        out = {b: slave.get_real(slave.vr(names[b]), np.empty(n)) for b in names if b not in RAIL_SIGNALS}
    finally:
        slave.close()
    raise_first(value_problems(out, bound), checked.path, instance)
    return out


def value_problems(out: Mapping[str, np.ndarray], bound: Mapping[str, Any]) -> list[Problem]:
    """The values an FMU reports at t = 0 against the interface: finite; the leading axle at ``x0``,
    the others behind it in order; every axle at ``speed``; positive loads; non-negative masses."""
    x0, speed = float(bound["x0"]), float(bound["speed"])
    problems = []
    for b, unit in (("x", "m"), ("v", "m/s"), ("F", "N"), (WHEEL_MASS, "kg")):
        if b in out:
            for i, value in enumerate(out[b], start=1):
                if not math.isfinite(value):
                    problems.append(Problem(f"output '{b}[{i}]' at t = 0", repr(float(value)), f"a finite value ({unit})"))
    if problems:
        return problems
    x, v, F = out["x"], out["v"], out["F"]
    tol = KINEMATICS_RTOL * max(1.0, abs(x0), float(np.max(np.abs(x))))
    if abs(x[0] - x0) > tol:
        problems.append(Problem("output 'x[1]' at t = 0", f"{x[0]:.9g} m", f"x0 = {x0:g} m: the leading axle starts where "
                                "the master puts it"))
    behind = np.flatnonzero(np.diff(x) > tol)
    if behind.size:
        i = int(behind[0]) + 2
        problems.append(Problem(f"output 'x[{i}]' at t = 0", f"{x[i - 1]:.9g} m, ahead of x[{i - 1}] = {x[i - 2]:.9g} m",
                                "axles in train order: axle 1 leads, each next one at or behind the previous"))
    for i in np.flatnonzero(np.abs(v - speed) > KINEMATICS_RTOL * max(1.0, abs(speed))):
        problems.append(Problem(f"output 'v[{i + 1}]' at t = 0", f"{v[i]:.9g} m/s", f"speed = {speed:g} m/s: every axle "
                                "moves at the train's speed"))
    for i in np.flatnonzero(F <= 0.0):
        problems.append(Problem(f"output 'F[{i + 1}]' at t = 0", f"{F[i]:.9g} N", "a positive static load (compression "
                                "positive, the wheelset's weight m_w g included)"))
    if WHEEL_MASS in out:
        for i in np.flatnonzero(out[WHEEL_MASS] < 0.0):
            problems.append(Problem(f"parameter '{WHEEL_MASS}[{i + 1}]'", f"{out[WHEEL_MASS][i]:.9g} kg", "a mass >= 0 kg"))
    return problems


def stated_problems(facts: VehicleFacts, n_axles: int | None, static_loads, where: str) -> list[Problem]:
    """What a scenario states of an FMU vehicle (``where``, e.g. ``train.vehicles[0]``) against what it reports."""
    problems = []
    if n_axles is not None and n_axles != facts.n_axles:
        problems.append(Problem("the axle count (x[i], F[i])", f"{facts.n_axles} axles in the FMU",
                                f"{n_axles} axles as {where}.n_axles states"))
    if static_loads is not None and len(static_loads) == facts.n_axles:
        stated = np.asarray(static_loads, dtype=float)
        tol = LOAD_RTOL * float(np.max(np.abs(facts.static_loads)))
        for i in np.flatnonzero(np.abs(stated - facts.static_loads) > tol):
            problems.append(Problem(f"the static load F[{i + 1}] at t = 0", f"{facts.static_loads[i]:.9g} N in the FMU",
                                    f"{stated[i]:.9g} N as {where}.static_loads states (within {LOAD_RTOL:g} of the "
                                    "largest load)"))
    elif static_loads is not None:
        problems.append(Problem("the axle count (x[i], F[i])", f"{facts.n_axles} axles in the FMU",
                                f"{len(static_loads)} axles, one per load of {where}.static_loads"))
    return problems


def replacement_problems(facts: VehicleFacts, offsets, static_loads, model: str) -> list[Problem]:
    """An FMU standing in for the shipped ``model`` against that model's axle ``offsets`` (m) and
    ``static_loads`` (N): it must carry the same axles and the same loads."""
    offsets, loads = np.asarray(offsets, dtype=float), np.asarray(static_loads, dtype=float)
    if facts.n_axles != offsets.size:
        return [Problem("the axle count (x[i], F[i])", f"{facts.n_axles} axles in the FMU",
                        f"{offsets.size} axles, as the model {model!r} it stands in for has")]
    problems = []
    for i in np.flatnonzero(np.abs(facts.offsets - offsets) > KINEMATICS_RTOL * max(1.0, float(np.max(np.abs(offsets))))):
        problems.append(Problem(f"output 'x[{i + 1}]' at t = 0", f"{facts.offsets[i]:.9g} m behind the leading axle",
                                f"{offsets[i]:.9g} m, as the model {model!r} it stands in for has"))
    tol = LOAD_RTOL * float(np.max(np.abs(loads)))
    for i in np.flatnonzero(np.abs(facts.static_loads - loads) > tol):
        problems.append(Problem(f"the static load F[{i + 1}] at t = 0", f"{facts.static_loads[i]:.9g} N in the FMU",
                                f"{loads[i]:.9g} N, the static load of the model {model!r} it stands in for in this scenario "
                                "(R_s of eq. 31 is computed with it)"))
    return problems
