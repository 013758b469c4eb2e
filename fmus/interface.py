"""The FMU interface of trainbridge: variable names, units, value references (the contract).

Every FMU is an FMI 2.0 co-simulation FMU built with PythonFMU. Variable names follow the
*structured* naming convention, 1-based: ``x[1]``, ``F[3]``. One **vehicle FMU** exists per
vehicle model type (:data:`VEHICLE_KINDS`; each instance one vehicle, chosen by its parameters,
or a consist of ``n`` identical cars, ``<ClassName>_x<n>.fmu``, with ``n`` times the axles in
train order); one **bridge FMU** per bridge definition (the linearised bridge about its
dead-load state, the monitored responses, the rail irregularity and ``K`` contact slots,
embedded at build time).

- A vehicle (axles ``i = 1..N`` in train order, axle 1 leads) outputs ``x[i], v[i]`` and
  ``F[i]``, the car's force on wheelset ``i`` without the wheelset's inertia (compression
  positive, static part included), and takes the rail motion ``z[i], zd[i]`` under its wheels;
  parameters ``x0, speed, dt``, :data:`VERSION_PARAMETER` (start :data:`INTERFACE_VERSION`) and
  its model's own (:data:`CAR_DATA`, :data:`POINT_PARAMETERS`); optional ``m_w[i]``.
- The bridge (slots ``k = 1..K``) takes ``x[k], v[k], F[k]`` and outputs ``z[k], zd[k], zdd[k]``
  (eqs. 17-19), the contact forces ``Fc[k] = F[k] + m_w[k] zdd[k]`` (eq. 9) and the monitored
  responses (:func:`response_output_name`); parameters ``dt``, ``m_w[k]``,
  :data:`REDUCTION_PARAMETERS` and :data:`CONTACT_PARAMETER` (unilateral contact: outputs
  ``airborne[k]``). An unused slot sits off the deck at :data:`OFF_DECK_X` and carries no load.
- Both may carry step Jacobians (:data:`BRIDGE_JACOBIAN`, :data:`VEHICLE_JACOBIAN`; a build option).
- Step semantics: inputs set before ``doStep(t, h)`` and outputs read after it are at ``t + h``;
  both sides integrate with Newmark's average-acceleration rule, so an iterating master that
  restores the states saved at ``t`` converges to the coupled solution. Every FMU can get, set and
  serialise its state; a failed step returns ``fmi2Discard`` with a logged message.

Value references are the positions in the lists of :func:`vehicle_variables` and
:func:`bridge_variables`; :func:`value_references` gives them by name. The whole contract, with
units, signs and the reasons for version 2, is docs/fmu_interface.md.

This module uses only the standard library: it is copied into every FMU.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

__all__ = ["Variable", "VehicleKind", "ResponseOutput", "VEHICLE_KINDS", "BRIDGE_CLASS", "BRIDGE_MODULE", "UNITS",
           "OFF_DECK_X", "BRIDGE_JACOBIAN", "VEHICLE_JACOBIAN", "jacobian_names", "PRESETS", "vehicle_variables",
           "vehicle_fmu_stem", "bridge_variables", "value_references", "block", "CAR_DATA", "POINT_PARAMETERS",
           "fmu_parameters", "spec_fields", "INTERFACE_VERSION", "WHEEL_SIGNALS", "RAIL_SIGNALS", "CONTACT_SIGNAL",
           "VERSION_PARAMETER", "VERSION_1_INPUTS", "WHEEL_MASS", "VERSION_VARIABLE", "SIGNAL_UNITS",
           "signal_variables", "value_type", "signal_names", "bridge_parameter_values", "REDUCTION_PARAMETERS",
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
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "s": {"s": 1}, "1/s": {"s": -1},
    "Hz": {"s": -1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2}, "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "m/N": {"kg": -1, "s": 2}, "m/(N.s)": {"kg": -1, "s": 1},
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
AIRBORNE_SIGNAL = "airborne"  #: the bridge's output of each slot's flight flag (1 in the air, else 0)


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
    """Structured names of ``count`` axles or slots, block after block: ``x[1]`` to ``x[n]``, then ``v[1]``, and so on."""
    return [f"{s}[{i}]" for s in signals for i in range(1, count + 1)]


def _signals(base: str, count: int, causality: str, start: float, unit: str, what: str) -> list[Variable]:
    return [Variable(f"{base}[{i}]", "Real", causality, start, unit, what.format(i=i)) for i in range(1, count + 1)]


def signal_variables(bases: Sequence[str], count: int, causality: str) -> list[Variable]:
    """The Real signals ``base[1]`` to ``base[count]`` of each of ``bases``, block after block (their
    units from :data:`SIGNAL_UNITS`): the coupling part of any vehicle FMU with ``count`` axles."""
    return [v for b in bases for v in _signals(b, count, causality, 0.0, SIGNAL_UNITS[b], f"{b}[{{i}}]")]


def value_type(value: object) -> str:
    """The FMI type of a parameter value: Boolean, Integer, String or Real."""
    kinds = ((bool, "Boolean"), (int, "Integer"), (str, "String"))  # bool first: a bool is an int
    return next((name for kind, name in kinds if isinstance(value, kind)), "Real")


def _check_n_cars(n_cars) -> int:
    if isinstance(n_cars, bool) or not isinstance(n_cars, int) or n_cars < 1:
        raise ValueError(f"n_cars = {n_cars!r}: expected an integer >= 1")
    return n_cars


def _vehicle_kind(model: str) -> VehicleKind:
    if model not in VEHICLE_KINDS:
        raise ValueError(f"vehicle model {model!r}: expected one of {sorted(VEHICLE_KINDS)}")
    return VEHICLE_KINDS[model]


def vehicle_fmu_stem(model: str, n_cars: int = 1) -> str:
    """File stem of the vehicle FMU of ``model`` carrying ``n_cars`` cars.

    ``"TrainbridgeCar10dof"`` for one car, ``"TrainbridgeCar10dof_x7"`` for a consist of seven.
    """
    n = _check_n_cars(n_cars)
    name = _vehicle_kind(model).class_name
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
    kind = _vehicle_kind(model)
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
    """Value references of ``base[1]``, ``base[2]``, ... in index order: ``block(vars, "F")``."""
    vrs = value_references(variables)
    n = next(i for i in range(1, len(vrs) + 2) if f"{base}[{i}]" not in vrs)  # the first index missing
    return [vrs[f"{base}[{i}]"] for i in range(1, n)]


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
