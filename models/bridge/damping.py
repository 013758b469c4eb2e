"""Damping for a code check: one ratio for every mode that counts (EN 1991-2 §6.4.6.3.1, Table 6.6).

EN 1991-2 gives one damping ratio ``zeta`` for the bridge; a dynamic analysis with it should damp
each retained mode by ``zeta``, no more. Two ways:

* a **modal bridge** gives every retained mode that ratio (modal damping, ``2 zeta w_i``);
* the **full FE model** needs a damping matrix: Rayleigh damping ``alpha M + beta K`` fitted at
  the first bending mode ``f1`` and at the cutoff ``fc`` (the greatest of 30 Hz, 1.5 f0 and f3,
  EN 1991-2 §6.4.6.5(4)). Its ratio ``alpha / (2 w) + beta w / 2`` is ``zeta`` at both and below
  it in between, so no retained mode is damped more than asked (it is above ``zeta`` below f1
  and above fc only). Fitting at the two lowest modes of a planar model instead can hit an axial
  mode, and a Rayleigh fit at bending modes 1 and 2 damps mode 3 by about 1.9 zeta.

Only modes that move the deck vertically count (:func:`vertical_mask`): a planar frame's axial
modes are never fitted at.
"""
from __future__ import annotations

import numpy as np

from .modal import rayleigh_from_modes, rayleigh_ratio

#: A mode moves the deck vertically when its largest vertical deck displacement is at least this
#: fraction of its largest displacement (axial modes of a beam reach about 1e-13).
VERTICAL_SHARE = 1e-3


def vertical_mask(shapes: np.ndarray, deck_dofs: np.ndarray) -> np.ndarray:
    """Which modes (columns of ``shapes``) move the deck vertically.

    Parameters
    ----------
    shapes : ndarray (n, N)
        Mode shapes over the reduced DOFs.
    deck_dofs : ndarray of int
        The deck's vertical reduced DOFs (free ones only).
    """
    top = np.abs(shapes).max(axis=0)
    deck = np.abs(shapes[deck_dofs]).max(axis=0)
    return (top > 0) & (deck >= VERTICAL_SHARE * top)  # a zero column moves nothing


def eurocode_cutoff_hz(freqs_hz: np.ndarray) -> float:
    """The greatest of 30 Hz, 1.5 f0 and f3 (EN 1991-2 §6.4.6.5(4)), Hz.

    ``freqs_hz`` are the lowest natural frequencies of the vertical (bending) modes, ascending
    (at least three, or all there are).
    """
    f = np.sort(np.asarray(freqs_hz, dtype=float))
    if not len(f):
        raise ValueError("freqs_hz = []: expected the lowest natural frequencies of the bridge")
    return float(max(30.0, 1.5 * f[0], f[min(2, len(f) - 1)]))


def check_ratio(ratio: float) -> float:
    """A damping ratio in [0, 1); ValueError naming it otherwise."""
    if isinstance(ratio, bool) or not np.isfinite(ratio) or not 0.0 <= ratio < 1.0:
        raise ValueError(f"ratio = {ratio!r}: expected a damping ratio from 0 to 1 (0.01 is 1 %)")
    return float(ratio)


def code_rayleigh(bending_hz: np.ndarray, ratio: float) -> tuple[tuple[float, float], float]:
    """Rayleigh ``(alpha, beta)`` giving ``ratio`` at the first bending mode and at the cutoff.

    Parameters
    ----------
    bending_hz : ndarray
        The lowest bending frequencies, Hz, ascending (three or more for the cutoff rule).
    ratio : float
        The code's damping ratio (0.01 is 1 %).

    Returns
    -------
    (alpha, beta), cutoff_hz
        Constants in 1/s and s, and the cutoff they were fitted at, Hz.
    """
    zeta = check_ratio(ratio)
    f = np.sort(np.asarray(bending_hz, dtype=float))
    if not len(f):
        raise ValueError("the bridge has no mode that moves the deck vertically: no damping to fit")
    fc = eurocode_cutoff_hz(f)  # at least 1.5 f0: always a second point to fit at
    return rayleigh_from_modes(f[0], fc, zeta, zeta), fc


def modal_ratios(freq_hz: np.ndarray, damping: np.ndarray) -> np.ndarray:
    """Damping ratio of modes whose ``2 zeta w`` is ``damping`` (1/s), at ``freq_hz`` (Hz)."""
    w = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)
    return np.asarray(damping) / (2.0 * w)  # float64 for any real dtype of damping: w is float64


def rayleigh_ratios(rayleigh: tuple[float, float], freq_hz: np.ndarray) -> np.ndarray:
    """Damping ratio of Rayleigh damping ``(alpha, beta)`` at each frequency (Hz)."""
    return np.asarray(rayleigh_ratio(rayleigh[0], rayleigh[1], freq_hz))  # float64: rayleigh_ratio converts f


def damping_table(freq_hz: np.ndarray, bending: np.ndarray, damping: np.ndarray, kind: str) -> dict:
    """For a run's summary: the modes (Hz), whether each bends the deck, and the ratio each gets.

    ``damping`` is each mode's ``2 zeta w`` (1/s); ``kind`` says where it came from
    (``"modal"``: one ratio per mode; ``"rayleigh"``: ``alpha M + beta K``).
    """
    ratios = modal_ratios(freq_hz, damping)
    return {"kind": kind, "modes": [{"hz": float(f), "bending": bool(b), "ratio": float(z)}
                                    for f, b, z in zip(freq_hz, bending, ratios)]}
