"""Names, units and descriptions of the bridge FMU's monitored-response outputs.

A response ``quantity`` at section (or cable) ``name`` is the Real output ``<quantity>_<name>``
(``moment_G``, ``tension_cable22``), measured from the dead-load state; its unit and sign
convention are in its description. The build names the outputs (:func:`response_output`), a
master finds them by the same rule (:func:`response_output_name`).
"""
from __future__ import annotations

import re

from .interface import ResponseOutput

__all__ = ["response_output", "response_output_name"]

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
