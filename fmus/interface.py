"""The FMU interface of trainbridge: variable names, units, value references (the contract).

Every FMU is an FMI 2.0 co-simulation FMU built with PythonFMU. Variable names follow the
*structured* naming convention, 1-based: ``x[1]``, ``F[3]``. One **vehicle FMU** exists per
vehicle model type (``car_10dof``, ``sprung_4axle``, ``sprung_2axle``, ``moving_mass_4axle``,
``moving_force_4axle``, ``sprung_mass``, ``moving_mass``, ``moving_force``); each instance is one
vehicle, chosen by its parameters. A vehicle FMU may also be built as a **consist** of ``n``
identical cars (build option ``n_cars``, file ``<ClassName>_x<n>.fmu``, e.g.
``TrainbridgeCar10dof_x7.fmu``): the same parameters describe every car, the cars are coupled
one behind the other (each car's front end at the previous car's rear end, i.e. spaced by the car
length ``l_3``) and the FMU simply has ``n`` times the axles, in train order. One **bridge FMU**
exists per bridge definition: the
linearised bridge (about its dead-load state), the monitored responses, the rail irregularity and
the number ``K`` of contact slots are embedded at build time.

Vehicle FMU (``N = n na`` axles: ``n`` cars, 1 unless built as a consist, of ``na`` axles each;
``i = 1..N`` in train order, axle 1 leads; axle ``(c - 1) na + j`` is axle ``j`` of car ``c``)

==============  =========  =======  ============================================================
variable        causality  unit     meaning
==============  =========  =======  ============================================================
``x[i]``        output     m        position of axle ``i`` along the deck at the FMU's time
``v[i]``        output     m/s      horizontal speed of axle ``i``
``F[i]``        output     N        force of the car on wheelset ``i`` (static part included,
                                    compression positive): the contact force without the
                                    wheelset's own inertia, which the bridge carries
``z[i]``        input      m        rail elevation under wheel ``i`` (deck displacement + r(x)),
                                    upward positive: the wheelset's displacement
``zd[i]``       input      m/s      total time derivative of ``z[i]``
``x0``          parameter  m        position of the leading axle (of the first car) at t = 0
``speed``       parameter  m/s      constant train speed (+x)
``dt``          parameter  s        expected communication step (the Newmark operators are
                                    prepared for it; another step size is accepted but costs a
                                    new factorisation the first time it is used)
``interface_    parameter  -        Integer, start :data:`INTERFACE_VERSION`: the version this FMU
version``                           implements; the master reads it from the model description
                                    and refuses any other (and any input ``zdd[i]`` of version 1)
``m_w[i]``      parameter  kg       optional (a user's FMU): wheelset mass of axle ``i``, which
                                    the bridge carries; absent means massless wheelsets
==============  =========  =======  ============================================================

A user's vehicle FMU needs only these variables; the master reads its axle count, axle
positions, static loads and wheelset masses from it at t = 0 (``orchestrator.vehicle_fmus``).

Model parameters: car types (``car_10dof`` and the simplified 4- and 2-axle models) take
``preset`` (Integer: 0 custom, 1 locomotive, 2 carriage; Tables 2 and 3 of Au, Wang & Cheung
2001), ``damping_case`` (Integer 1..3: Table 3, half, zero), the car data ``m_v, I_v, m_f, I_f,
m_w, k_1, c_1, k_2, c_2, l_1, l_2, l_3`` (used when ``preset = 0``), ``use_rayleigh`` (Boolean)
with ``rayleigh_alpha, rayleigh_beta`` (custom cars), and ``g``. ``sprung_mass`` takes ``mass,
wheel_mass, stiffness, damping, g``; ``moving_mass`` takes ``mass, g``; ``moving_force`` takes
``force``.

Bridge FMU (``K`` slots, ``k = 1..K``)

==================  =========  ========  ========================================================
variable            causality  unit      meaning
==================  =========  ========  ========================================================
``x[k]``            input      m         position of the wheel using slot ``k``
``v[k]``            input      m/s       its horizontal speed
``F[k]``            input      N         force of the car on the wheelset in slot ``k``
``z[k]``            output     m         deck displacement under the wheel plus r(x) (eq. 17)
``zd[k]``           output     m/s       total time derivative (eq. 18)
``zdd[k]``          output     m/s2      second total time derivative (eq. 19)
``Fc[k]``           output     N         wheel-rail contact force ``F[k] + m_w[k] zdd[k]``
                                         (eq. 9; compression positive)
``m_w[k]``          parameter  kg        mass of the wheelset in slot ``k`` (0: massless)
``<q>_<section>``   output     m, N.m,   monitored responses, e.g. ``deflection_M`` (upward
                               N         positive), ``moment_G`` (sagging positive),
                                         ``tension_cable22`` (tension positive); measured from
                                         the dead-load state
``dt``              parameter  s         expected communication step (see above)
``contact``         parameter  -         Integer: 0 bilateral (default), 1 unilateral (below)
``airborne[k]``     output     -         Real: 1 while the wheelset in slot ``k`` is in the air
                                         (unilateral contact), else 0
==================  =========  ========  ========================================================

A slot whose ``x`` is off the deck carries no load and returns ``z = zd = zdd = 0``; the start
value of every ``x[k]`` is :data:`OFF_DECK_X`, so unused slots can simply be left alone.

The bridge is the full FE model, or its lowest natural modes, by the fixed parameters
:data:`REDUCTION_PARAMETERS` (``reduction``, ``modes``, ``cutoff_hz``, ``static_correction``;
``trainbridge.models.bridge.modal_bridge``); the outputs keep their meaning either way.

Unilateral contact (``contact = 1``): in each ``doStep`` the bridge decides, for the ``F`` it is
given, which wheels are in the air (from the last step's set, each wheel switching at most once: a
wheel whose ``Fc`` would be tensile leaves the rail; one that would end the step below the rail,
coming down onto it, lands: a plastic impact, it takes the rail's motion and ``Fc`` carries the
impulse ``m_w (zd - v) / h``, ``v`` its free-flight velocity). A flying wheel has ``Fc = 0`` and
outputs its own motion, Newmark on its own state under ``m_w zdd = -F`` (``dz/dF = -1/(m_w ca)``);
the vehicle FMUs are unchanged. A wheelset with ``m_w[k] = 0`` cannot fly (that step is
discarded). The wheels' states are part of the FMU state.

Step semantics
--------------
Inputs set before ``doStep(t, h)`` are the values at the **end** of the step, ``t + h``; outputs
read after it are at ``t + h``. Both FMUs integrate with Newmark's average-acceleration rule
(the same scheme and step as :func:`trainbridge.models.solvers.coupled.solve_coupled`):

* the vehicle FMU takes the wheel motion ``z, zd`` at ``t + h`` and returns ``F`` (and
  ``x``, ``v``) at ``t + h``;
* the bridge FMU takes ``x, v, F`` at ``t + h`` and returns ``z, zd, zdd``, the contact forces
  ``Fc`` and the responses at ``t + h``.

Interface version 2 (:data:`INTERFACE_VERSION`): the wheelsets' masses ride with the bridge as
moving masses; the vehicles give only their suspension forces, driven by displacement and
velocity. No acceleration feeds a force through the interface, so a master that does not
iterate is stable for heavy wheelsets (the lag runs through springs and dampers only).

A master predicts the wheel positions at ``t + h`` from the vehicle outputs at ``t``
(``x + v h``, exact at constant speed), then iterates bridge and vehicles within the step (restoring
the FMU states saved at ``t``) until the contact forces agree: the fixed point is the monolithic
(coupled) solution. Stepping once per step without iteration (a plain fixed-step master, e.g.
libcosim or FMPy's SSP runner) works too but lags the coupling by one step.

Every FMU declares ``canGetAndSetFMUstate`` and ``canSerializeFMUstate``; the whole numerical
state (numpy arrays, time, the bridge's cached history terms) is saved by copy. A failed step
returns ``fmi2Discard`` with a logged message (category ``logStatusDiscard``); nothing is
changed, so a master can restore and retry.

Value references are the positions in the lists returned by :func:`vehicle_variables` and
:func:`bridge_variables` (vehicle: ``x, v, F, z, zd`` blocks of ``N`` each, then the
parameters; bridge: ``x, v, F, z, zd, zdd, Fc`` blocks of ``K`` each, then ``dt``, the ``m_w``
block, the step Jacobians, the responses, the representation, ``contact``, the ``airborne``
block). An FMU built without the step Jacobians (a build option) lacks only them; the later
references move up. :func:`value_references` gives them by name for a given FMU.

The README ("Using the FMUs in other tools") shows a vehicle FMU driven from FMPy.

This module uses only the standard library: it is copied into every FMU.
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

__all__ = ["Variable", "VehicleKind", "ResponseOutput", "VEHICLE_KINDS", "BRIDGE_CLASS", "BRIDGE_MODULE",
           "UNITS", "OFF_DECK_X", "BRIDGE_JACOBIAN", "VEHICLE_JACOBIAN", "jacobian_names", "PRESETS", "vehicle_variables", "vehicle_fmu_stem", "bridge_variables",
           "value_references", "block", "response_output_name", "response_output", "CAR_DATA",
           "POINT_PARAMETERS", "fmu_parameters", "spec_fields", "INTERFACE_VERSION", "WHEEL_SIGNALS",
           "RAIL_SIGNALS", "CONTACT_SIGNAL", "VERSION_PARAMETER", "VERSION_1_INPUTS", "WHEEL_MASS",
           "VERSION_VARIABLE", "SIGNAL_UNITS", "signal_variables", "value_type", "signal_names", "bridge_parameter_values", "REDUCTION_PARAMETERS",
           "reduction_fields", "CONTACT_PARAMETER", "CONTACT_CODES", "AIRBORNE_SIGNAL"]

#: Start value of the bridge slots' ``x[k]``: far off the deck, so an unused slot carries no load.
OFF_DECK_X = -1.0e6

#: ``preset`` parameter of the car-type vehicle FMUs.
PRESETS = {0: "custom", 1: "locomotive", 2: "carriage"}

#: Car data parameters of the car-type vehicle FMUs (used with ``preset = 0``), in order.
CAR_DATA = ("m_v", "I_v", "m_f", "I_f", "m_w", "k_1", "c_1", "k_2", "c_2", "l_1", "l_2", "l_3")

#: Model parameters of the single-axle vehicle FMUs (``g`` apart), in order.
POINT_PARAMETERS = {"sprung_mass": ("mass", "wheel_mass", "stiffness", "damping"), "moving_mass": ("mass",),
                    "moving_force": ("force",)}

#: Units used in the model descriptions: name -> SI base-unit exponents (FMI 2.0 BaseUnit).
UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "Hz": {"s": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "m/N": {"kg": -1, "s": 2},
    "m/(N.s)": {"kg": -1, "s": 1},
}

#: Model identifier (class name) and module name of the bridge slave.
BRIDGE_CLASS = "TrainbridgeBridge"
BRIDGE_MODULE = "tb_bridge_slave"


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable.

    Attributes
    ----------
    name : str
        Structured name, e.g. ``"x[1]"``.
    type : {"Real", "Integer", "Boolean"}
    causality : {"input", "output", "parameter"}
    start : float, int or bool
        Start value (inputs and parameters: the default; outputs: the value before the first
        step).
    unit : str or None
        A key of :data:`UNITS` (Real variables only).
    description : str
    """

    name: str
    type: str
    causality: str
    start: float | int | bool
    unit: str | None = None
    description: str = ""

    @property
    def variability(self) -> str:
        """``fixed`` for parameters, ``continuous`` for Real signals, ``discrete`` otherwise."""
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"


@dataclass(frozen=True)
class ResponseOutput:
    """A monitored bridge response exposed as an output: name, unit, description."""

    name: str
    unit: str
    description: str


@dataclass(frozen=True)
class VehicleKind:
    """One vehicle FMU type: model key, axle count, class (model identifier), module, parameters."""

    model: str
    n_axles: int
    class_name: str
    module: str
    parameters: tuple[Variable, ...]


def _p(name: str, start, unit: str | None, description: str, type_: str = "Real") -> Variable:
    return Variable(name, type_, "parameter", start, unit, description)


_KINEMATICS = (
    _p("x0", 0.0, "m", "position of the leading axle at t = 0"),
    _p("speed", 100.0 / 3.6, "m/s", "constant speed of the vehicle along +x"),
    _p("dt", 0.005, "s", "expected communication step size"),
)

#: Version of the coupling interface described above (2: wheelset masses on the bridge's side).
INTERFACE_VERSION = 2
#: The declaration of the interface version every vehicle FMU carries (:data:`VERSION_PARAMETER`).
VERSION_VARIABLE = _p("interface_version", INTERFACE_VERSION, None, "version of the trainbridge vehicle FMU interface this FMU "
                      "implements (read by the master, never set)", "Integer")

# Defaults of the car data: the paper's locomotive (Table 2), so preset = 0 starts from a valid car.
_CAR = (
    _p("preset", 1, None, "0 custom (car data below), 1 locomotive, 2 carriage (Table 2)", "Integer"),
    _p("damping_case", 1, None, "1 Table 3 Rayleigh damping, 2 half of it, 3 none (presets)", "Integer"),
    _p("m_v", 90.958e3, "kg", "car body mass"),
    _p("I_v", 2880.0e3, "kg.m2", "car body pitch inertia"),
    _p("m_f", 10.175e3, "kg", "mass of each bogie frame"),
    _p("I_f", 226.3e3, "kg.m2", "pitch inertia of each bogie frame"),
    _p("m_w", 4.522e3, "kg", "mass of each axle with its wheels"),
    _p("k_1", 55000.0e3, "N/m", "secondary suspension stiffness"),
    _p("c_1", 0.0, "N.s/m", "secondary suspension damping"),
    _p("k_2", 10710.0e3, "N/m", "primary suspension stiffness"),
    _p("c_2", 0.0, "N.s/m", "primary suspension damping"),
    _p("l_1", 12.0, "m", "distance between the bogie centres"),
    _p("l_2", 3.6, "m", "axle base of a bogie"),
    _p("l_3", 23.1, "m", "overall body length"),
    _p("use_rayleigh", False, None, "custom car: Rayleigh damping (alpha, beta) instead of c_1, c_2", "Boolean"),
    _p("rayleigh_alpha", 0.0, "1/s", "Rayleigh mass coefficient (custom car)"),
    _p("rayleigh_beta", 0.0, "s", "Rayleigh stiffness coefficient (custom car)"),
    _p("g", 9.81, "m/s2", "gravitational acceleration"),
)
_SPRUNG_MASS = (
    _p("mass", 5750.0, "kg", "sprung mass"),
    _p("wheel_mass", 0.0, "kg", "unsprung (wheel) mass"),
    _p("stiffness", 1595e3, "N/m", "suspension stiffness"),
    _p("damping", 0.0, "N.s/m", "suspension damping"),
    _p("g", 9.81, "m/s2", "gravitational acceleration"),
)
_MOVING_MASS = (
    _p("mass", 5750.0, "kg", "moving mass"),
    _p("g", 9.81, "m/s2", "gravitational acceleration"),
)
_MOVING_FORCE = (_p("force", 56407.5, "N", "constant downward force (compression positive)"),)


#: The bridge FMU's representation of the bridge (``models.bridge.modal_bridge.Reduction``).
REDUCTION_PARAMETERS = (
    _p("reduction", 0, None, "0 the full FE model, 1 its lowest natural modes (modal)", "Integer"),
    _p("modes", 0, None, "modal: number of modes kept; 0 all modes up to cutoff_hz", "Integer"),
    _p("cutoff_hz", 0.0, "Hz", "modal, modes = 0: keep the modes up to this frequency; 0 the Eurocode cutoff "
       "(the greatest of 30 Hz, 1.5 f0 and f3)"),
    _p("static_correction", True, None, "modal: the responses carry the truncated modes' static response to the "
       "wheel loads", "Boolean"),
)


#: The bridge FMU's contact law (``models.contact.laws.CONTACT_LAWS``) by its code.
CONTACT_CODES = {"bilateral": 0, "unilateral": 1}
CONTACT_PARAMETER = _p("contact", 0, None, "0 bilateral (every wheel follows the rail), 1 unilateral (a wheel may "
                       "leave the rail and fly)", "Integer")
#: The bridge's output of each slot's flight flag (1 in the air, 0 on the rail).
AIRBORNE_SIGNAL = "airborne"


def _kind(model: str, n_axles: int, class_name: str, params: tuple[Variable, ...]) -> VehicleKind:
    return VehicleKind(model, n_axles, class_name, f"tb_vehicle_{model}", params + _KINEMATICS)


#: Every vehicle FMU type by model key.
VEHICLE_KINDS: dict[str, VehicleKind] = {
    k.model: k
    for k in (
        _kind("car_10dof", 4, "TrainbridgeCar10dof", _CAR),
        _kind("sprung_4axle", 4, "TrainbridgeSprung4axle", _CAR),
        _kind("sprung_2axle", 2, "TrainbridgeSprung2axle", _CAR),
        _kind("moving_mass_4axle", 4, "TrainbridgeMovingMass4axle", _CAR),
        _kind("moving_force_4axle", 4, "TrainbridgeMovingForce4axle", _CAR),
        _kind("sprung_mass", 1, "TrainbridgeSprungMass", _SPRUNG_MASS),
        _kind("moving_mass", 1, "TrainbridgeMovingMass", _MOVING_MASS),
        _kind("moving_force", 1, "TrainbridgeMovingForce", _MOVING_FORCE),
    )
}


def _with_defaults(params: Sequence[Variable], defaults: Mapping[str, object] | None) -> list[Variable]:
    defaults = dict(defaults or {})
    out = []
    for p in params:
        if p.name in defaults:
            value = defaults.pop(p.name)
            cast = {"Real": float, "Integer": int, "Boolean": bool}[p.type]
            p = replace(p, start=cast(value))
        out.append(p)
    if defaults:
        raise ValueError(f"unknown parameters {sorted(defaults)}; expected some of {[p.name for p in params]}")
    return out


#: The Integer parameter by which a vehicle FMU declares the interface version it implements;
#: the master reads its start value from the model description and refuses any other.
VERSION_PARAMETER = "interface_version"
#: Inputs of interface version 1 (the wheels' accelerations fed a force): a version-2 master
#: never sets them, so an FMU that still has them was written for the other interface.
VERSION_1_INPUTS = ("zdd",)
#: Optional vehicle FMU parameter array: the mass of each wheelset, kg (the bridge carries it).
WHEEL_MASS = "m_w"
#: Units of the coupling signals.
SIGNAL_UNITS = {"x": "m", "v": "m/s", "F": "N", "z": "m", "zd": "m/s", "zdd": "m/s2", "Fc": "N"}
#: What a wheel tells the bridge: vehicle outputs and bridge inputs, per axle / slot, in block order.
WHEEL_SIGNALS = ("x", "v", "F")
#: What the bridge tells a wheel (eqs. 17-18): bridge outputs and vehicle inputs, in block order.
RAIL_SIGNALS = ("z", "zd")
#: The bridge's output of the wheel-rail contact force per slot (eq. 9).
CONTACT_SIGNAL = "Fc"


#: The step Jacobians the FMUs offer as extra outputs (optional for a master, see
#: :func:`jacobian_names`): of the bridge, d z / d F and d zd / d F over all slots; of a
#: vehicle, d F / d z and d F / d zd over all its axles (zero between different cars).
BRIDGE_JACOBIAN = (("z", "F"), ("zd", "F"))
VEHICLE_JACOBIAN = (("F", "z"), ("F", "zd"))


def jacobian_name(output: str, input_: str, i: int, j: int) -> str:
    """``"dz_dF[i,j]"``: the derivative of output ``output[i]`` by input ``input_[j]`` (1-based)."""
    return f"d{output}_d{input_}[{i},{j}]"


def jacobian_names(pairs: Sequence[tuple[str, str]], count: int, group: int | None = None) -> list[str]:
    """Names of the Jacobian entries of ``pairs`` over ``count`` slots or axles, block after block,
    row-major; with ``group``, only entries between axles of the same car (``group`` axles each)."""
    g = group or count
    return [jacobian_name(o, u, i, j) for o, u in pairs for i in range(1, count + 1) for j in range(1, count + 1)
            if (i - 1) // g == (j - 1) // g]


def _jacobian(pairs, count: int, group: int | None, what: str, unit: dict[tuple[str, str], str]) -> list[Variable]:
    names = jacobian_names(pairs, count, group)
    per = len(names) // len(pairs)
    return [Variable(n, "Real", "output", 0.0, unit[p], what.format(o=p[0], u=p[1]))
            for k, p in enumerate(pairs) for n in names[k * per : (k + 1) * per]]


def signal_names(signals: Sequence[str], count: int) -> list[str]:
    """Structured names of ``count`` axles or slots, block after block: ``x[1] .. x[n], v[1] ..``."""
    return [f"{s}[{i}]" for s in signals for i in range(1, count + 1)]


def _signals(base: str, count: int, causality: str, start: float, unit: str, what: str) -> list[Variable]:
    return [Variable(f"{base}[{i}]", "Real", causality, start, unit, what.format(i=i)) for i in range(1, count + 1)]


def signal_variables(bases: Sequence[str], count: int, causality: str) -> list[Variable]:
    """The Real signals ``base[1] .. base[count]`` of each of ``bases``, block after block (their
    units from :data:`SIGNAL_UNITS`): the coupling part of any vehicle FMU with ``count`` axles."""
    return [v for b in bases for v in _signals(b, count, causality, 0.0, SIGNAL_UNITS[b], f"{b}[{{i}}]")]


def value_type(value: object) -> str:
    """The FMI type of a parameter value: Boolean, Integer, String or Real."""
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    return "String" if isinstance(value, str) else "Real"


def _check_n_cars(n_cars) -> int:
    if isinstance(n_cars, bool) or not isinstance(n_cars, int) or n_cars < 1:
        raise ValueError(f"n_cars = {n_cars!r}: expected an integer >= 1")
    return n_cars


def vehicle_fmu_stem(model: str, n_cars: int = 1) -> str:
    """File stem of the vehicle FMU of ``model`` carrying ``n_cars`` cars.

    ``"TrainbridgeCar10dof"`` for one car, ``"TrainbridgeCar10dof_x7"`` for a consist of seven.
    """
    if model not in VEHICLE_KINDS:
        raise ValueError(f"vehicle model {model!r}: expected one of {sorted(VEHICLE_KINDS)}")
    n = _check_n_cars(n_cars)
    name = VEHICLE_KINDS[model].class_name
    return name if n == 1 else f"{name}_x{n}"


def vehicle_variables(model: str, defaults: Mapping[str, object] | None = None, n_cars: int = 1,
                      jacobians: bool = True) -> list[Variable]:
    """All variables of the vehicle FMU of ``model``, in value-reference order.

    Parameters
    ----------
    model : str
        A key of :data:`VEHICLE_KINDS`.
    defaults : mapping, optional
        Parameter start values overriding the built-in ones.
    n_cars : int, default 1
        Number of identical cars the FMU carries (a consist): ``n_cars`` times the axles.
    jacobians : bool, default True
        Whether the FMU has the step Jacobian outputs :data:`VEHICLE_JACOBIAN` (without them the
        later value references move up).
    """
    if model not in VEHICLE_KINDS:
        raise ValueError(f"vehicle model {model!r}: expected one of {sorted(VEHICLE_KINDS)}")
    kind = VEHICLE_KINDS[model]
    na = kind.n_axles * _check_n_cars(n_cars)
    return (
        _signals("x", na, "output", 0.0, "m", "position of axle {i}")
        + _signals("v", na, "output", 0.0, "m/s", "horizontal speed of axle {i}")
        + _signals("F", na, "output", 0.0, "N", "force of the car on wheelset {i} (contact force less the "
                   "wheelset's inertia), static part included, compression positive")
        + _signals("z", na, "input", 0.0, "m", "rail elevation under wheel {i} at the end of the step")
        + _signals("zd", na, "input", 0.0, "m/s", "total time derivative of z[{i}]")
        + _with_defaults(kind.parameters, defaults)
        + (_jacobian(VEHICLE_JACOBIAN, na, None,
                     "step Jacobian d {o}[i] / d {u}[j] (zero between cars), constant while the step size is: for a "
                     "master that iterates (optional)", {("F", "z"): "N/m", ("F", "zd"): "N.s/m"}) if jacobians else [])
        + [VERSION_VARIABLE]  # last, so that no value reference of an earlier build moved
    )


def bridge_variables(n_slots: int, responses: Sequence[ResponseOutput], dt: float = 0.005,
                     start: Mapping[str, float] | None = None, jacobians: bool = True) -> list[Variable]:
    """All variables of a bridge FMU with ``n_slots`` contact slots, in value-reference order.

    ``start``: start values of inputs and parameters by name (``x[1]``, ``m_w[1]``, ...), so that a
    bridge built for a system starts as the system does, even under a master that binds nothing.
    ``jacobians``: whether it has the step Jacobian outputs :data:`BRIDGE_JACOBIAN` (without them the
    later value references move up).
    """
    if isinstance(n_slots, bool) or not isinstance(n_slots, int) or n_slots < 1:
        raise ValueError(f"n_slots = {n_slots!r}: expected an integer >= 1")
    names = [r.name for r in responses]
    if len(set(names)) != len(names):
        raise ValueError(f"response output names must be unique, got {names}")
    K = n_slots
    out = (
        _signals("x", K, "input", OFF_DECK_X, "m", "position of the wheel in slot {i}")
        + _signals("v", K, "input", 0.0, "m/s", "horizontal speed of the wheel in slot {i}")
        + _signals("F", K, "input", 0.0, "N", "force of the car on the wheelset in slot {i}, compression positive")
        + _signals("z", K, "output", 0.0, "m", "rail elevation under slot {i}: deck displacement plus r(x)")
        + _signals("zd", K, "output", 0.0, "m/s", "total time derivative of z[{i}]")
        + _signals("zdd", K, "output", 0.0, "m/s2", "second total time derivative of z[{i}]")
        + _signals("Fc", K, "output", 0.0, "N", "wheel-rail contact force in slot {i}: F plus the wheelset's inertia")
        + [_p("dt", float(dt), "s", "expected communication step size")]
        + [_p(f"m_w[{i}]", 0.0, "kg", f"mass of the wheelset in slot {i} (moving with it)") for i in range(1, K + 1)]
        + (_jacobian(BRIDGE_JACOBIAN, K, None,
                     "step Jacobian d {o}[i] / d {u}[j] of the last doStep (its start state, x and v fixed; 0 before "
                     "the first): for a master that iterates (optional)", {("z", "F"): "m/N", ("zd", "F"): "m/(N.s)"})
           if jacobians else [])
        + [Variable(r.name, "Real", "output", 0.0, r.unit, r.description) for r in responses]
        + list(REDUCTION_PARAMETERS)  # last, so that no value reference of version 2 moved
        + [CONTACT_PARAMETER]  # then the contact law, the same way
        + _signals(AIRBORNE_SIGNAL, K, "output", 0.0, None, "1 while the wheelset in slot {i} is in the air, else 0")
    )
    if start:
        unknown = sorted(set(start) - {v.name for v in out if v.causality != "output"})
        if unknown:
            raise ValueError(f"start values for {unknown}: expected inputs or parameters of the bridge FMU")
        cast = {"Real": float, "Integer": int, "Boolean": bool}
        out = [replace(v, start=cast[v.type](start[v.name])) if v.name in start else v for v in out]
    return out


def bridge_parameter_values(dt: float, wheel_masses: Sequence[float], n_slots: int,
                            reduction: Mapping[str, object] | None = None,
                            contact: str = "bilateral") -> dict[str, object]:
    """Parameter values of a bridge FMU instance: ``dt`` (s) and each slot's wheelset mass ``m_w[k]``
    (kg); slot ``k`` carries the train's axle ``k``, slots beyond the train's axles are massless.

    ``reduction``: the fields of a ``models.bridge.modal_bridge.Reduction`` (``kind``, ``modes``,
    ``cutoff_hz``, ``static_correction``); a modal one sets the :data:`REDUCTION_PARAMETERS`.
    ``contact``: a key of :data:`CONTACT_CODES`; unilateral sets ``contact`` (bilateral is its default).
    """
    if len(wheel_masses) > n_slots:
        raise ValueError(f"{len(wheel_masses)} wheelsets for {n_slots} slots: expected one slot per axle")
    masses = [float(m) for m in wheel_masses] + [0.0] * (n_slots - len(wheel_masses))
    out: dict[str, object] = {"dt": float(dt), **{f"m_w[{k}]": m for k, m in enumerate(masses, start=1)}}
    r = reduction or {"kind": "none"}
    if r["kind"] == "modal":  # else the parameters' defaults: the full model
        out.update(reduction=1, modes=int(r.get("modes") or 0), cutoff_hz=float(r.get("cutoff_hz") or 0),
                   static_correction=bool(r.get("static_correction", True)))
    if CONTACT_CODES[contact]:
        out["contact"] = CONTACT_CODES[contact]
    return out


def reduction_fields(p: Mapping[str, object]) -> dict[str, object]:
    """The fields of a ``models.bridge.modal_bridge.Reduction`` (which checks them) from a bridge FMU's
    parameter values ``p``: the inverse of :func:`bridge_parameter_values`."""
    kind = {0: "none", 1: "modal"}.get(p["reduction"])
    if kind is None:
        raise ValueError(f"reduction = {p['reduction']!r}: expected 0 (the full FE model) or 1 (its lowest modes)")
    out = {"kind": kind, "modes": None if p["modes"] == 0 else p["modes"],
           "cutoff_hz": None if p["cutoff_hz"] == 0 else p["cutoff_hz"], "static_correction": p["static_correction"]}
    given = [f"{k} = {p[k]!r}" for k, unset in (("modes", None), ("cutoff_hz", None), ("static_correction", True))
             if out[k] != unset]
    if kind == "none" and given:
        raise ValueError(f"{', '.join(given)}: only with reduction = 1 (modal)")
    return out


def value_references(variables: Sequence[Variable]) -> dict[str, int]:
    """Value reference of every variable by name (its position in ``variables``)."""
    return {v.name: k for k, v in enumerate(variables)}


def block(variables: Sequence[Variable], base: str) -> list[int]:
    """Value references of ``base[1]``, ``base[2]``, ... in index order (e.g. ``block(vars, "F")``)."""
    vrs = value_references(variables)
    out = []
    i = 1
    while f"{base}[{i}]" in vrs:
        out.append(vrs[f"{base}[{i}]"])
        i += 1
    return out


_RESPONSE_WORDS = {"deflection": "Deflection", "moment": "Bending moment", "shear": "Shear force",
                   "axial": "Axial force", "tension": "Tension"}
_RESPONSE_SIGNS = {"deflection": "upward positive", "moment": "sagging positive", "shear": "dM/dx",
                   "axial": "tension positive", "tension": "tension positive"}
_RESPONSE_UNITS = {"deflection": "m", "moment": "N.m", "shear": "N", "axial": "N", "tension": "N"}


def response_output_name(quantity: str, name: str) -> str:
    """FMI output name of a monitored response, e.g. ``("moment", "G") -> "moment_G"``."""
    safe = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
    return f"{quantity}_{safe}"


def response_output(quantity: str, name: str) -> ResponseOutput:
    """The :class:`ResponseOutput` of a response ``quantity`` at section (or cable) ``name``."""
    if quantity not in _RESPONSE_UNITS:
        raise ValueError(f"response quantity {quantity!r}: expected one of {sorted(_RESPONSE_UNITS)}")
    where = f"cable {name[5:]}" if quantity == "tension" and str(name).startswith("cable") else f"section {name}"
    text = f"{_RESPONSE_WORDS[quantity]} at {where} ({_RESPONSE_SIGNS[quantity]}, from the dead-load state)"
    return ResponseOutput(response_output_name(quantity, name), _RESPONSE_UNITS[quantity], text)


# ------------------------------------------------------------- vehicle description <-> parameters
def fmu_parameters(model: str, preset: str | None, damping_case: int, params: Mapping[str, object],
                   g: float) -> dict[str, object]:
    """Model parameter values of a vehicle FMU from the fields of a vehicle specification.

    Parameters
    ----------
    model : str
        A key of :data:`VEHICLE_KINDS`.
    preset : {"locomotive", "carriage"} or None
        One of the paper's cars (car models), or None for the explicit ``params``.
    damping_case : int
        Damping case of a preset (1..3).
    params : mapping
        Explicit parameters: the car data :data:`CAR_DATA` (and optionally ``rayleigh_alpha`` in
        1/s, ``rayleigh_beta`` in s) or the single-axle parameters :data:`POINT_PARAMETERS`,
        SI units.
    g : float
        Gravitational acceleration, m/s^2 (not a parameter of ``moving_force``).

    Returns
    -------
    dict
        Parameter values by FMU variable name; :func:`spec_fields` is the inverse.
    """
    if model in POINT_PARAMETERS:
        p: dict[str, object] = {k: float(params[k]) for k in POINT_PARAMETERS[model]}
    elif preset is not None:
        codes = {name: code for code, name in PRESETS.items()}
        p = {"preset": codes[preset], "damping_case": int(damping_case)}
    else:
        p = {"preset": 0, **{k: float(params[k]) for k in CAR_DATA}}
        alpha, beta = params.get("rayleigh_alpha"), params.get("rayleigh_beta")
        if alpha is not None or beta is not None:
            p.update(use_rayleigh=True, rayleigh_alpha=float(alpha or 0.0), rayleigh_beta=float(beta or 0.0))
    if model != "moving_force":  # a given force does not depend on g
        p["g"] = float(g)
    return p


def spec_fields(model: str, p: Mapping[str, object]) -> dict[str, object]:
    """Fields of the vehicle specification (``model, preset, damping_case, params, g``) of a
    vehicle FMU's parameter values ``p`` (the inverse of :func:`fmu_parameters`).

    Raises ``ValueError`` for a ``preset`` other than 0, 1 or 2. Without ``g`` (``moving_force``)
    the specification keeps its default.
    """
    out: dict[str, object] = {"model": model}
    if "g" in p:
        out["g"] = p["g"]
    if model in POINT_PARAMETERS:
        return {**out, "params": tuple((k, p[k]) for k in POINT_PARAMETERS[model])}
    preset = p["preset"]
    if preset in (1, 2):
        return {**out, "preset": PRESETS[preset], "damping_case": p["damping_case"]}
    if preset != 0:
        raise ValueError(f"preset = {preset!r}: expected 0 (custom), 1 (locomotive) or 2 (carriage)")
    params = [(k, p[k]) for k in CAR_DATA]
    if p["use_rayleigh"]:
        params += [("rayleigh_alpha", p["rayleigh_alpha"]), ("rayleigh_beta", p["rayleigh_beta"])]
    return {**out, "params": tuple(params)}
