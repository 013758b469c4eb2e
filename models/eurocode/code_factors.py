"""Dynamic factors of EN 1991-2 (railway bridges), to set beside computed impact factors.

* :func:`phi2`, :func:`phi3`: the dynamic factors of §6.4.5.2 (6.4.5.2(3), eqs. 6.4 and 6.5)
  applied to Load Model 71, for carefully maintained and for standard track;
* :func:`phi_prime`, :func:`phi_double_prime`, :func:`real_train_factor`: Annex C, the dynamic
  enhancement of a real train, ``1 + phi' + 0.5 phi''`` on carefully maintained track
  (``1 + phi' + phi''`` on standard track).

Inputs: the determinant length ``L_phi`` (m, Table 6.2), the first natural bending frequency of
the loaded bridge ``n0`` (Hz) and the speed ``v`` (m/s). Compare ``1 + I`` of a run with these.
"""
from __future__ import annotations

import numpy as np


def _positive(name: str, value, unit: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a) & (a > 0)):
        raise ValueError(f"{name} = {value!r}: expected a positive value in {unit}")
    return a


def phi2(L_phi):
    """``Phi_2 = 1.44 / (sqrt(L_phi) - 0.2) + 0.82`` within [1.00, 1.67] (EN 1991-2 eq. 6.4).

    Carefully maintained track; ``L_phi`` in m.
    """
    L = _positive("L_phi", L_phi, "m")
    return np.clip(1.44 / (np.sqrt(L) - 0.2) + 0.82, 1.0, 1.67)


def phi3(L_phi):
    """``Phi_3 = 2.16 / (sqrt(L_phi) - 0.2) + 0.73`` within [1.00, 2.00] (EN 1991-2 eq. 6.5).

    Standard maintenance; ``L_phi`` in m.
    """
    L = _positive("L_phi", L_phi, "m")
    return np.clip(2.16 / (np.sqrt(L) - 0.2) + 0.73, 1.0, 2.0)


def phi_prime(v, L_phi, n0):
    """``phi' = K / (1 - K + K^4)`` for ``K < 0.76``, else 1.325, with ``K = v / (2 L_phi n0)``
    (EN 1991-2 Annex C, eqs. C.1 and C.2).

    ``v`` in m/s (>= 0), ``L_phi`` in m, ``n0`` in Hz.
    """
    v = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(v) & (v >= 0)):
        raise ValueError(f"v = {v!r}: expected a speed >= 0 m/s")
    K = v / (2.0 * _positive("L_phi", L_phi, "m") * _positive("n0", n0, "Hz"))
    with np.errstate(divide="ignore", invalid="ignore"):
        low = K / (1.0 - K + K ** 4)
    return np.where(K < 0.76, low, 1.325)


def phi_double_prime(v, L_phi, n0):
    """``phi'' = alpha/100 [56 exp(-(L/10)^2) + 50 (L n0 / 80 - 1) exp(-(L/20)^2)]``, at least 0,
    with ``alpha = v / 22`` up to 22 m/s and 1 above (EN 1991-2 Annex C, eq. C.3).

    The effect of track irregularities; ``v`` in m/s, ``L_phi`` in m, ``n0`` in Hz.
    """
    v = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(v) & (v >= 0)):
        raise ValueError(f"v = {v!r}: expected a speed >= 0 m/s")
    L, n = _positive("L_phi", L_phi, "m"), _positive("n0", n0, "Hz")
    alpha = np.minimum(v / 22.0, 1.0)
    value = alpha / 100.0 * (56.0 * np.exp(-(L / 10.0) ** 2) + 50.0 * (L * n / 80.0 - 1.0) * np.exp(-(L / 20.0) ** 2))
    return np.maximum(value, 0.0)


def real_train_factor(v, L_phi, n0, track: str = "careful"):
    """``1 + phi' + 0.5 phi''`` (carefully maintained track) or ``1 + phi' + phi''`` (standard)."""
    weights = {"careful": 0.5, "standard": 1.0}
    if track not in weights:
        raise ValueError(f"track = {track!r}: expected 'careful' or 'standard'")
    return 1.0 + phi_prime(v, L_phi, n0) + weights[track] * phi_double_prime(v, L_phi, n0)


#: EN 1991-2 Table 6.2 (main girders, continuous): ``k`` of ``L_phi = k L_m`` over n spans.
CONTINUOUS_K = {2: 1.2, 3: 1.3, 4: 1.4}
CONTINUOUS_K_MANY = 1.5  # n >= 5


def determinant_length(spans) -> float:
    """``L_phi`` of main girders (EN 1991-2 Table 6.2: simply supported, and continuous), m.

    One span: the span. Continuous over n spans: ``k L_m`` with the mean span ``L_m`` and
    ``k = 1.2, 1.3, 1.4, 1.5`` for n = 2, 3, 4, >= 5, but not less than the longest span.
    """
    L = _positive("spans", spans, "m").ravel()
    if len(L) == 1:
        return float(L[0])
    k = CONTINUOUS_K.get(len(L), CONTINUOUS_K_MANY)
    return float(max(k * L.mean(), L.max()))
