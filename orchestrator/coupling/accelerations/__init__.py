"""Accelerations of the coupling iteration and their registry.

An acceleration forms the next iterate ``v_{k+1}`` from the current one ``v_k`` and the
subsystems' answer ``v~_k`` (:class:`Acceleration`); :data:`ACCELERATIONS` maps the names used
in options and scenarios to the classes.
"""

from __future__ import annotations

from .base import Acceleration
from .iqnils import IQNILS
from .iqnimvj import IQNIMVJ
from .newton import InterfaceNewton
from .relaxation import AitkenRelaxation, ConstantRelaxation, NoAcceleration

__all__ = [
    "ACCELERATIONS",
    "IQNILS",
    "IQNIMVJ",
    "InterfaceNewton",
    "Acceleration",
    "AitkenRelaxation",
    "ConstantRelaxation",
    "NoAcceleration",
]

#: Acceleration registry; :class:`CouplingConfig` also accepts a subclass of
#: :class:`Acceleration` directly.
ACCELERATIONS: dict[str, type[Acceleration]] = {
    "none": NoAcceleration,
    "constant": ConstantRelaxation,
    "aitken": AitkenRelaxation,
    "iqn-ils": IQNILS,
    "iqn-imvj": IQNIMVJ,
    "newton": InterfaceNewton,
}
