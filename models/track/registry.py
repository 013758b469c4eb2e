"""Rail irregularities r(x), acting on the bridge only: the registry of kinds and its factory.

Every irregularity evaluates ``(r, dr/dx, d2r/dx2)`` (m, -, 1/m), vectorised over any array
shape, and is exactly zero outside its active range (the bridge ``[x_start, x_end]``, or the part
of it covered by a measured file): off the bridge the rail is rigid and smooth (DESIGN.md s. 3).
The wheel sees ``z = y_b + r`` and the total derivatives ``v r'`` and ``v^2 r''`` (eqs. 17-19 of
Au, Wang & Cheung 2001; :func:`trainbridge.models.contact.rail.rail_motion`).

Kinds (registry :data:`IRREGULARITIES`, factory :func:`make_irregularity`):

* ``none`` -- smooth rail;
* ``sine`` -- ``r = A sin(2 pi x / L + phase)`` (the paper: A = 0.005 m, L = 11.5 m);
  both in :mod:`~trainbridge.models.track.irregularity`;
* ``psd``  -- a random profile from a published one-sided PSD by the spectral representation
  method with seeded random phases (spectra in :data:`SPECTRA`, :mod:`~trainbridge.models.track.psd`);
* ``file`` -- a measured profile (two columns x, r in m), interpolated by a cubic spline or linearly
  (:mod:`~trainbridge.models.track.measured`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, fields
from typing import Any

from .irregularity import Irregularity, NoIrregularity, SineIrregularity
from .measured import INTERPOLATIONS, FileIrregularity, read_profile
from .psd import SPECTRA, PSDIrregularity, TrackSpectrum, fra_psd, german_psd

__all__ = [
    "Irregularity",
    "NoIrregularity",
    "SineIrregularity",
    "PSDIrregularity",
    "FileIrregularity",
    "INTERPOLATIONS",
    "TrackSpectrum",
    "fra_psd",
    "german_psd",
    "SPECTRA",
    "IRREGULARITIES",
    "make_irregularity",
    "read_profile",
]

#: Irregularity kinds: ``kind -> class(x_start=..., x_end=..., **params)``.
IRREGULARITIES: dict[str, type] = {
    "none": NoIrregularity,
    "sine": SineIrregularity,
    "psd": PSDIrregularity,
    "file": FileIrregularity,
}


def _parameters(cls: type) -> tuple[set[str], set[str]]:
    """A kind's parameter names and the required ones (its init fields other than the extent)."""
    own = [f for f in fields(cls) if f.init and f.name not in ("x_start", "x_end")]
    return {f.name for f in own}, {f.name for f in own if f.default is MISSING}


def make_irregularity(spec: Mapping[str, Any] | None, x_start: float, x_end: float) -> Irregularity:
    """Build an irregularity from a dict such as ``{"kind": "sine", "amplitude": 0.005, "wavelength": 11.5}``.

    Parameters
    ----------
    spec : mapping or None
        ``kind`` (one of :data:`IRREGULARITIES`) plus that kind's parameters; None means
        ``{"kind": "none"}``.
    x_start, x_end : float
        Bridge extent, m.
    """
    if spec is None:
        spec = {"kind": "none"}
    if not isinstance(spec, Mapping):
        raise ValueError(f"irregularity spec = {spec!r}: expected a mapping with a 'kind' key")
    params = dict(spec)
    kind = params.pop("kind", None)
    if kind not in IRREGULARITIES:
        raise ValueError(f"irregularity kind = {kind!r}: expected one of {sorted(IRREGULARITIES)}")
    known, required = _parameters(IRREGULARITIES[kind])
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"irregularity {kind!r}: unknown parameters {unknown}; expected {sorted(known)}")
    missing = sorted(required - set(params))
    if missing:
        raise ValueError(f"irregularity {kind!r}: missing parameters {missing}")
    return IRREGULARITIES[kind](x_start=x_start, x_end=x_end, **params)
