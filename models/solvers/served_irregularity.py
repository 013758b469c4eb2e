"""The rail irregularity under the wheels as compiled code, for the bridge step served from C.

:func:`irregularity_arrays` describes an irregularity of :mod:`~trainbridge.models.track` by flat
arrays (a kind code, parameters and, for a piecewise polynomial profile, its breaks and value /
slope / curvature table); :func:`evaluate` computes ``(r, r', r'')`` at one position from them,
as the profile's ``evaluate`` does (zero outside the active range widened by the end tolerance).
The sums are those of the numpy profile in another order, so the values agree with it to rounding;
the served bridge step uses this evaluation whenever the kind has one, from C and from Python
alike. A kind without one (a user's own class) is described as :data:`UNSUPPORTED` and its steps
build the map in Python.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import jit as _jit
from ..track.irregularity import END_TOLERANCE, NoIrregularity, SineIrregularity
from ..track.measured import FileIrregularity
from ..track.psd import PSDIrregularity

#: Kind codes.
UNSUPPORTED, NONE, SINE, PIECEWISE = -1, 0, 1, 2
#: Parameters: active range (m), then amplitude (m), wave number (1/m), phase (rad) of a sine, or
#: whether the breaks of a piecewise profile are uniform.
P_LO, P_HI, P_AMPLITUDE, P_WAVENUMBER, P_PHASE = range(5)
P_UNIFORM = 2


class IrregularityArrays(NamedTuple):
    """``kind`` (one of the codes), ``params`` (5,), ``breaks`` (n + 1,) and ``table`` (n, d, 3): the
    coefficients of ``t^k`` of the value, slope and curvature on each interval (empty for other kinds)."""

    kind: int
    params: np.ndarray
    breaks: np.ndarray
    table: np.ndarray


def irregularity_arrays(irr) -> IrregularityArrays:
    """The flat description of ``irr`` (:data:`UNSUPPORTED` for a class not known here: a subclass
    may evaluate otherwise).

    The track classes keep their range and piecewise tables as private fields (``_lo``, ``_hi``,
    ``_poly``); they are read here for the exact classes this module mirrors.
    """
    params = np.zeros(5)
    empty = (np.zeros(1), np.zeros((1, 1, 3)))
    kind = type(irr)
    if kind is NoIrregularity:
        return IrregularityArrays(NONE, params, *empty)
    if kind not in (SineIrregularity, FileIrregularity, PSDIrregularity):
        return IrregularityArrays(UNSUPPORTED, params, *empty)
    params[P_LO], params[P_HI] = irr._lo, irr._hi
    if kind is SineIrregularity:
        params[P_AMPLITUDE], params[P_WAVENUMBER], params[P_PHASE] = (irr.amplitude, 2.0 * math.pi / irr.wavelength,
                                                                      irr.phase)
        return IrregularityArrays(SINE, params, *empty)
    poly = irr._poly
    params[P_UNIFORM] = 1.0 if poly.uniform else 0.0
    return IrregularityArrays(PIECEWISE, params, np.ascontiguousarray(poly.breaks, dtype=float),
                              np.ascontiguousarray(poly._table, dtype=float))


@_jit.compiled_body
def evaluate(kind, params, breaks, table, x):
    """``(r, r', r'')`` (m, -, 1/m) at ``x`` (m) of the irregularity described by the arrays."""
    if kind == NONE or not (x >= params[P_LO] - END_TOLERANCE and x <= params[P_HI] + END_TOLERANCE):
        return 0.0, 0.0, 0.0
    if kind == SINE:
        k = params[P_WAVENUMBER]
        arg = k * x + params[P_PHASE]
        s, c = math.sin(arg), math.cos(arg)
        a = params[P_AMPLITUDE]
        return a * s, (a * k) * c, (-a * k * k) * s
    n = table.shape[0]
    if params[P_UNIFORM] != 0.0:
        b0 = breaks[0]
        i = int((x - b0) * (n / (breaks[n] - b0)))
    else:
        i = np.searchsorted(breaks, x, side="right") - 1
    i = min(max(i, 0), n - 1)
    t = x - breaks[i]
    r0 = r1 = r2 = 0.0
    tk = 1.0
    for k in range(table.shape[1]):  # t^k times the value, slope and curvature coefficients
        r0 += tk * table[i, k, 0]
        r1 += tk * table[i, k, 1]
        r2 += tk * table[i, k, 2]
        tk *= t
    return r0, r1, r2


#: :func:`evaluate` compiled into its callers (the served bridge step), or as it is without numba.
evaluate_inlined = _jit.jit_inlined(evaluate) if _jit.available() else evaluate
