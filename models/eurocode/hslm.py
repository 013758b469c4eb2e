"""The High Speed Load Model trains of EN 1991-2 Annex E: HSLM-A1 ... A10 and HSLM-B.

Each train is symmetric: a power car, an end coach, ``N`` intermediate coaches of length ``D``
on shared (articulated) bogies of axle spacing ``d``, an end coach and a power car; every axle
carries ``P`` (Table E.1). The fixed dimensions are those of Figure E.1:

* power car: two bogies of axle spacing 3 m, 11 m from the front bogie's rear axle to the rear
  bogie's front axle (axles at 0, 3, 14 and 17 m), so bogie centres 14 m apart;
* 3.525 m from the power car's last axle to the first axle of the end coach's outer bogie;
* the end coach's bogie centres ``D - 1.7625 - d/2`` apart (so that its inner bogie is the first
  of the articulated ones), then ``N + 1`` articulated bogies every ``D``.

That makes ``4 + 4 + 2 (N + 3)`` axles, e.g. 50 for HSLM-A1 over 397.525 m.

HSLM-B (for simply supported spans under 7 m) is ``N`` point forces of 170 kN at a uniform
spacing ``d``, ``N`` (10 to 20) and ``d`` (2.5 to 3.5 m) read from Figure E.4 for the span.
:data:`FIGURE_E4` holds them at the spans the figure labels; for another span they are given.
"""
from __future__ import annotations

import numpy as np

from ..vehicles.base import Vehicle
from ..vehicles.external import axle_vehicle
from ..vehicles.trains import Train

#: Table E.1: number of intermediate coaches N, coach length D (m), bogie axle spacing d (m),
#: axle load P (N).
TABLE_E1 = {
    1: (18, 18.0, 2.0, 170e3),
    2: (17, 19.0, 3.5, 200e3),
    3: (16, 20.0, 2.0, 180e3),
    4: (15, 21.0, 3.0, 190e3),
    5: (14, 22.0, 2.0, 170e3),
    6: (13, 23.0, 2.0, 180e3),
    7: (13, 24.0, 2.0, 190e3),
    8: (12, 25.0, 2.5, 190e3),
    9: (11, 26.0, 2.0, 210e3),
    10: (11, 27.0, 2.0, 210e3),
}

#: Figure E.1: the power car's axle positions from its front axle, m, and the gap to the end coach.
POWER_CAR = (0.0, 3.0, 14.0, 17.0)
POWER_TO_COACH = 3.525

#: HSLM-B: the force of each point (N), and the ranges of N and of d (m) in Figure E.4.
HSLM_B_FORCE = 170e3
HSLM_B_COUNTS = (10, 20)
HSLM_B_SPACINGS = (2.5, 3.5)

#: Figure E.4 at the spans it labels: span L (m) -> (N, d in m). Between them the figure is read
#: by the user (``[train] hslm_b = { n, d }``).
FIGURE_E4 = {1.0: (10, 3.5), 1.6: (10, 3.0), 2.5: (10, 3.0), 2.8: (15, 3.0), 3.2: (15, 3.0), 3.5: (20, 3.0),
             3.8: (20, 3.25), 4.2: (20, 3.25), 4.5: (15, 3.5), 4.8: (20, 2.5), 5.5: (10, 2.5), 5.8: (15, 3.5),
             6.5: (10, 3.5)}

#: Shipped names (``[train] preset``), ``hslm_a1`` ... ``hslm_a10`` and ``hslm_b``.
HSLM_B = "hslm_b"
HSLM_PRESETS = tuple(f"hslm_a{k}" for k in TABLE_E1) + (HSLM_B,)

#: Vehicle models an HSLM train can run as.
HSLM_MODELS = ("moving_force", "moving_mass")


def hslm_number(preset: str) -> int:
    """``"hslm_a7"`` -> 7."""
    if preset not in HSLM_PRESETS or preset == HSLM_B:
        raise ValueError(f"preset = {preset!r}: expected one of {', '.join(HSLM_PRESETS)}")
    return int(preset[len("hslm_a"):])


def hslm_axles(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Axle positions behind the leading axle (m) and axle loads (N) of HSLM-A``k``."""
    N, D, d, P = TABLE_E1[k]
    front = list(POWER_CAR)
    x = front[-1] + POWER_TO_COACH  # the end coach's outer bogie
    bogies = [x]
    x += D - 1.7625 - d / 2.0
    for _ in range(N + 1):  # the articulated bogies, one every D
        bogies.append(x)
        x += D
    bogies.append(bogies[-1] + D - 1.7625 - d / 2.0)  # the other end coach's outer bogie
    coaches = [b + s for b in bogies for s in (0.0, d)]
    rear0 = coaches[-1] + POWER_TO_COACH
    rear = [rear0 + (POWER_CAR[-1] - p) for p in reversed(POWER_CAR)]
    offsets = np.array(front + coaches + rear)
    return offsets, np.full(len(offsets), P)


def hslm_b_axles(n: int, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Axle positions behind the leading axle (m) and loads (N) of HSLM-B: ``n`` forces of 170 kN
    every ``d`` m (Figure E.4's ranges: ``n`` 10 to 20, ``d`` 2.5 to 3.5 m)."""
    lo, hi = HSLM_B_COUNTS
    if isinstance(n, bool) or int(n) != n or not lo <= n <= hi:
        raise ValueError(f"n = {n!r}: expected a whole number of forces from {lo} to {hi} (EN 1991-2 Figure E.4)")
    dlo, dhi = HSLM_B_SPACINGS
    if not dlo <= d <= dhi:
        raise ValueError(f"d = {d!r}: expected a spacing from {dlo} to {dhi} m (EN 1991-2 Figure E.4)")
    return np.arange(int(n)) * float(d), np.full(int(n), HSLM_B_FORCE)


def hslm_b_of_span(span: float) -> tuple[int, float]:
    """``(N, d)`` of HSLM-B for a span Figure E.4 labels (m); ValueError naming them otherwise."""
    for L, nd in FIGURE_E4.items():
        if abs(span - L) < 1e-6:
            return nd
    labelled = ", ".join(f"{L:g}" for L in FIGURE_E4)
    raise ValueError(f"span = {span!r} m: Figure E.4 labels N and d at {labelled} m only; give them for this span "
                     "([train] hslm_b = { n = ..., d = ... })")


def hslm_vehicle(preset: str, model: str = "moving_force", g: float = 9.81,
                 hslm_b: tuple[int, float] | None = None) -> Vehicle:
    """HSLM-A``k`` or HSLM-B as moving forces (``P`` per axle) or moving masses (``P / g`` per axle).

    One vehicle carries every axle: the model has no suspension, so the train is its axle loads
    (``trains.train_from_vehicles([hslm_vehicle(...)])`` makes it a train). ``hslm_b``: HSLM-B's
    ``(N, d)`` (d in m).
    """
    if model not in HSLM_MODELS:
        raise ValueError(f"model = {model!r}: expected one of {', '.join(HSLM_MODELS)} for an HSLM train")
    if preset == HSLM_B:
        if hslm_b is None:
            raise ValueError("HSLM-B needs its N and d (Figure E.4): hslm_b = (n, d)")
        offsets, loads = hslm_b_axles(*hslm_b)
    else:
        offsets, loads = hslm_axles(hslm_number(preset))
    mass = loads / g if model == "moving_mass" else None
    return axle_vehicle(preset.upper().replace("_", "-"), model, offsets, loads, mass)


def is_point_train(train: Train) -> bool:
    """Whether ``train`` is one vehicle of several point axles without suspension (an HSLM train as
    :func:`hslm_vehicle` builds it)."""
    v = train.vehicles[0]
    return train.n_vehicles == 1 and v.model in HSLM_MODELS and v.n_axles > 1


def point_train(train: Train, g: float = 9.81) -> Train:
    """The same axles as single-axle vehicles (moving forces or moving masses) at the same places.

    The FMUs know single-axle point vehicles (each instance placed by its own ``x0``), not a
    vehicle of 50 axles: this is an HSLM train as they run it. Axle loads (N), wheel masses (kg)
    and positions are those of ``train`` (:func:`is_point_train`); ``g`` in m/s^2.
    """
    from ..vehicles.simple import moving_force, moving_mass

    if not is_point_train(train):
        raise ValueError("point_train: expected one vehicle of point axles (moving forces or moving masses)")
    v = train.vehicles[0]
    if v.model == "moving_mass":
        axles = [moving_mass(float(m), g=g, name=f"{v.name} axle {k + 1}") for k, m in enumerate(v.m_w)]
    else:
        axles = [moving_force(float(p), name=f"{v.name} axle {k + 1}") for k, p in enumerate(v.static_loads)]
    return Train(vehicles=tuple(axles), vehicle_offsets=np.asarray(train.axle_offsets, dtype=float))
