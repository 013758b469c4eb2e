"""Random rail profiles from published track spectra (the ``psd`` irregularity).

:func:`fra_psd` and :func:`german_psd` are the one-sided vertical-profile PSDs of the FRA track
classes and of the German high-speed lines; :data:`SPECTRA` names them. A
:class:`PSDIrregularity` samples a profile from one by the spectral representation method with
seeded random phases.
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from ..checks import positive as _positive
from .irregularity import Triple, _check_range, _OnBridge, _Piecewise, _quintic_hermite

__all__ = ["fra_psd", "german_psd", "TrackSpectrum", "SPECTRA", "PSDIrregularity"]

logger = logging.getLogger(__name__)


def fra_psd(omega: Any, A: float, omega1: float = 0.0233, omega2: float = 0.131) -> np.ndarray:
    """FRA vertical-profile PSD (track classes 1-6), one-sided, Omega in cycles/m.

    ``S(Omega) = A Omega2^2 (Omega^2 + Omega1^2) / (Omega^4 (Omega^2 + Omega2^2))``

    Parameters
    ----------
    omega : array_like
        Spatial frequency Omega = 1/wavelength, cycles/m (> 0).
    A : float
        Roughness coefficient in m^2 (cycle/m) (numerically 15.53e-8 ... 0.98e-8 for classes
        1-6); with it S comes out in m^2/(cycle/m).
    omega1, omega2 : float
        Break frequencies, cycles/m.

    Returns
    -------
    ndarray
        One-sided PSD S, m^2/(cycle/m): the variance is ``int_0^inf S dOmega``.
    """
    w2 = np.asarray(omega, dtype=float) ** 2
    return A * omega2**2 * (w2 + omega1**2) / (w2 * w2 * (w2 + omega2**2))


def german_psd(omega: Any, A_v: float, omega_c: float = 0.8246, omega_r: float = 0.0206) -> np.ndarray:
    """German high-speed vertical-profile PSD, one-sided, Omega in rad/m.

    ``S(Omega) = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))``

    Parameters
    ----------
    omega : array_like
        Spatial angular frequency Omega = 2 pi / wavelength, rad/m.
    A_v : float
        Roughness coefficient, m rad (4.032e-7 low, 10.80e-7 high interference).
    omega_c, omega_r : float
        Break frequencies, rad/m.

    Returns
    -------
    ndarray
        One-sided PSD S, m^2/(rad/m): the variance is ``int_0^inf S dOmega``.
    """
    w2 = np.asarray(omega, dtype=float) ** 2
    return A_v * omega_c**2 / ((w2 + omega_r**2) * (w2 + omega_c**2))


@dataclass(frozen=True)
class TrackSpectrum:
    """A one-sided track-profile PSD ``S(Omega)`` with its frequency unit.

    Parameters
    ----------
    name : str
    unit : {"cycles/m", "rad/m"}
        Unit of Omega: ``Omega = 1/lambda`` or ``Omega = 2 pi / lambda``.
    density : callable
        ``density(Omega) -> S``, S in m^2 per unit of Omega.
    """

    name: str
    unit: str
    density: Callable[[np.ndarray], np.ndarray]

    def __post_init__(self) -> None:
        if self.unit not in ("cycles/m", "rad/m"):
            raise ValueError(f"unit = {self.unit!r}: expected 'cycles/m' or 'rad/m'")

    def __call__(self, omega: Any) -> np.ndarray:
        return self.density(np.asarray(omega, dtype=float))

    def frequency(self, wavelength: Any) -> np.ndarray:
        """Omega (in this spectrum's unit) of a wavelength in m."""
        lam = np.asarray(wavelength, dtype=float)
        return (1.0 if self.unit == "cycles/m" else 2.0 * math.pi) / lam

    @property
    def to_rad_per_m(self) -> float:
        """Factor turning Omega into an angular wavenumber, rad/m."""
        return 2.0 * math.pi if self.unit == "cycles/m" else 1.0


_FRA_A = (15.53e-8, 8.85e-8, 4.92e-8, 2.75e-8, 1.57e-8, 0.98e-8)

#: Published track spectra by name: ``fra1`` .. ``fra6`` (FRA classes, 6 is the best track),
#: ``german_low``, ``german_high`` (German high-speed, low / high interference).
SPECTRA: dict[str, TrackSpectrum] = {
    **{
        f"fra{i + 1}": TrackSpectrum(f"fra{i + 1}", "cycles/m", partial(fra_psd, A=a))
        for i, a in enumerate(_FRA_A)
    },
    "german_low": TrackSpectrum("german_low", "rad/m", partial(german_psd, A_v=4.032e-7)),
    "german_high": TrackSpectrum("german_high", "rad/m", partial(german_psd, A_v=10.80e-7)),
}


@dataclass(frozen=True, eq=False)
class PSDIrregularity(_OnBridge):
    """Random profile from a one-sided PSD by the spectral representation method.

    ``r(x) = sum_k a_k cos(kappa_k x + phi_k)``, ``a_k = sqrt(2 int_{bin k} S dOmega)``,
    ``kappa_k`` the angular wavenumber (rad/m) of the bin centre, ``phi_k`` uniform on
    [0, 2 pi) from ``numpy.random.default_rng(seed)``. The band ``[wavelength_min,
    wavelength_max]`` is cut into ``n_components`` equal bins in Omega; each bin's power is
    integrated by Simpson's rule, so the profile's variance (ensemble, or spatial over one period
    ``2 pi / d_kappa``) equals the integral of S over the band.

    r, r', r'' are computed exactly at grid nodes (spacing <= wavelength_min /
    points_per_wavelength) and interpolated by C2 quintic Hermite polynomials, so evaluation is
    cheap and r'' is continuous.

    Parameters
    ----------
    spectrum : str or TrackSpectrum
        A key of :data:`SPECTRA` or a spectrum object.
    seed : int
        Seed (>= 0): the same seed gives a bitwise identical profile.
    x_start, x_end : float
        Bridge extent, m.
    wavelength_min, wavelength_max : float, default 1 and 80
        Wavelength band, m.
    n_components : int, optional
        Number of frequency bins. Default: enough for the profile not to repeat within twice
        the bridge length (at least 1024).
    points_per_wavelength : int, default 8
        Interpolation nodes per shortest wavelength.
    """

    spectrum: Any
    seed: int
    x_start: float
    x_end: float
    wavelength_min: float = 1.0
    wavelength_max: float = 80.0
    n_components: int | None = None
    points_per_wavelength: int = 8
    amplitudes: np.ndarray = field(init=False, repr=False)
    wavenumbers: np.ndarray = field(init=False, repr=False)
    phases: np.ndarray = field(init=False, repr=False)
    _poly: _Piecewise = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        xs, xe = _check_range(self.x_start, self.x_end)
        for k, v in (("x_start", xs), ("x_end", xe), ("_lo", xs), ("_hi", xe)):
            set_(self, k, v)
        spec = self.spectrum
        if isinstance(spec, str):
            if spec not in SPECTRA:
                raise ValueError(f"spectrum = {spec!r}: expected one of {sorted(SPECTRA)} or a TrackSpectrum")
            spec = SPECTRA[spec]
        elif not isinstance(spec, TrackSpectrum):
            raise ValueError(f"spectrum = {spec!r}: expected one of {sorted(SPECTRA)} or a TrackSpectrum")
        set_(self, "spectrum", spec)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed = {self.seed!r}: expected an integer >= 0")
        lam_min = _positive("wavelength_min", self.wavelength_min)
        lam_max = _positive("wavelength_max", self.wavelength_max)
        if lam_max <= lam_min:
            raise ValueError(f"wavelength_max = {self.wavelength_max!r}: expected > wavelength_min = {lam_min!r} m")
        set_(self, "wavelength_min", lam_min)
        set_(self, "wavelength_max", lam_max)
        ppw = self.points_per_wavelength
        if isinstance(ppw, bool) or not isinstance(ppw, (int, np.integer)) or ppw < 3:
            raise ValueError(f"points_per_wavelength = {ppw!r}: expected an integer >= 3")

        lo, hi = float(spec.frequency(lam_max)), float(spec.frequency(lam_min))
        length = xe - xs
        n = self.n_components
        if n is None:
            # Band in cycles/m times twice the length: the profile's period exceeds 2 x length.
            band_cycles = (hi - lo) * spec.to_rad_per_m / (2.0 * math.pi)
            n = max(1024, math.ceil(2.0 * band_cycles * length))
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n_components = {self.n_components!r}: expected an integer >= 1")
        n = int(n)
        set_(self, "n_components", n)

        edges = np.linspace(lo, hi, n + 1)
        mid = 0.5 * (edges[:-1] + edges[1:])
        width = np.diff(edges)
        power = width / 6.0 * (spec(edges[:-1]) + 4.0 * spec(mid) + spec(edges[1:]))  # Simpson per bin
        if not np.all(np.isfinite(power)) or np.any(power < 0.0):
            raise ValueError(f"spectrum {spec.name!r}: PSD is not finite and >= 0 over the band")
        amplitudes = np.sqrt(2.0 * power)
        kappa = mid * spec.to_rad_per_m
        phases = np.random.default_rng(int(self.seed)).uniform(0.0, 2.0 * math.pi, n)
        period = 2.0 * math.pi / (width[0] * spec.to_rad_per_m)
        if period < length * (1.0 - 1e-9):
            logger.warning(
                "psd irregularity: n_components = %d makes the profile repeat every %.1f m, "
                "shorter than the bridge (%.1f m)", n, period, length,
            )
        for arr in (amplitudes, kappa, phases):
            arr.setflags(write=False)
        set_(self, "amplitudes", amplitudes)
        set_(self, "wavenumbers", kappa)
        set_(self, "phases", phases)

        n_int = max(1, math.ceil(length * ppw / lam_min))
        nodes = np.linspace(xs, xe, n_int + 1)
        y, dy, d2y = self.exact(nodes)
        set_(self, "_poly", _Piecewise(nodes, _quintic_hermite(nodes, y, dy, d2y), uniform=True))

    @property
    def variance(self) -> float:
        """Nominal variance ``sum a_k^2 / 2`` of the profile, m^2."""
        return float(0.5 * np.sum(self.amplitudes**2))

    def exact(self, x: Any) -> Triple:
        """r, r', r'' by direct summation of the components (slow; for reference), no mask."""
        x = np.asarray(x, dtype=float)
        flat = x.reshape(-1)
        out = np.empty((3, flat.size))
        a, k, p = self.amplitudes, self.wavenumbers, self.phases
        ak, akk = a * k, a * k * k
        chunk = max(1, 2_000_000 // max(1, k.size))  # bound the temporary (points x components)
        for i in range(0, flat.size, chunk):
            arg = np.multiply.outer(flat[i : i + chunk], k) + p
            c, s = np.cos(arg), np.sin(arg)
            out[0, i : i + chunk] = c @ a
            out[1, i : i + chunk] = -(s @ ak)
            out[2, i : i + chunk] = -(c @ akk)
        return out[0].reshape(x.shape), out[1].reshape(x.shape), out[2].reshape(x.shape)

    def _raw(self, x: np.ndarray) -> Triple:
        return self._poly(x)
