"""Rail irregularities r(x), acting on the bridge only.

Every irregularity evaluates ``(r, dr/dx, d2r/dx2)`` (m, -, 1/m), vectorised over any array
shape, and is exactly zero outside its active range (the bridge ``[x_start, x_end]``, or the part
of it covered by a measured file): off the bridge the rail is rigid and smooth (DESIGN.md s. 3).
The wheel sees ``z = y_b + r`` and the total derivatives ``v r'`` and ``v^2 r''`` (eqs. 17-19 of
Au, Wang & Cheung 2001; :func:`trainbridge.models.kinematics.rail_motion`).

Kinds (registry :data:`IRREGULARITIES`, factory :func:`make_irregularity`):

* ``none`` -- smooth rail;
* ``sine`` -- ``r = A sin(2 pi x / L + phase)`` (the paper: A = 0.005 m, L = 11.5 m);
* ``psd``  -- a random profile from a published one-sided PSD by the spectral representation
  method with seeded random phases (spectra in :data:`SPECTRA`);
* ``file`` -- a measured profile (two columns x, r in m), interpolated by a cubic spline.

Every kind accepts ``taper`` (m, default 0): a C2 smooth ramp (quintic smoothstep) over that
length at both ends of the active range, which removes the step in r at the ends.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy.interpolate import CubicSpline
from .checks import real as _real, positive as _positive

__all__ = [
    "Irregularity",
    "NoIrregularity",
    "SineIrregularity",
    "PSDIrregularity",
    "FileIrregularity",
    "TrackSpectrum",
    "fra_psd",
    "german_psd",
    "SPECTRA",
    "IRREGULARITIES",
    "make_irregularity",
    "read_profile",
]

logger = logging.getLogger(__name__)

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------






def _check_range(x_start: Any, x_end: Any) -> tuple[float, float]:
    xs, xe = _real("x_start", x_start), _real("x_end", x_end)
    if xe <= xs:
        raise ValueError(f"x_end = {x_end!r}: expected x_end > x_start = {xs!r} m")
    return xs, xe


def _smoothstep(s: np.ndarray) -> Triple:
    """Quintic smoothstep w(s) = 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (1 beyond), w', w''."""
    s = np.clip(s, 0.0, 1.0)
    w = s**3 * (10.0 + s * (-15.0 + 6.0 * s))
    dw = 30.0 * s**2 * (1.0 - s) ** 2
    d2w = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return w, dw, d2w


# ---------------------------------------------------------------------------------------------
# Interface
# ---------------------------------------------------------------------------------------------


@runtime_checkable
class Irregularity(Protocol):
    """Rail irregularity on the bridge: ``evaluate(x) -> (r, dr/dx, d2r/dx2)``."""

    x_start: float
    x_end: float

    def evaluate(self, x: Any) -> Triple:  # pragma: no cover - protocol
        """Return ``(r, r', r'')`` (m, -, 1/m) with the shape of ``x``; zero off the bridge."""
        ...


#: Distance (m) within which a point beyond an end of the active range still counts as inside it
#: (equal to ``bridge.DECK_END_TOLERANCE``: positions computed along different paths must agree).
END_TOLERANCE = 1e-7


class _OnBridge:
    """Shared machinery: masking to the active range and the optional end taper.

    Subclasses set ``_lo``, ``_hi`` (active range) and implement ``_raw(x)`` for x inside it.
    """

    _lo: float
    _hi: float
    taper: float

    def _raw(self, x: np.ndarray) -> Triple:
        raise NotImplementedError

    def _check_taper(self) -> None:
        taper = _real("taper", self.taper)
        if taper < 0.0 or 2.0 * taper > self._hi - self._lo:
            raise ValueError(
                f"taper = {self.taper!r}: expected 0 <= taper <= half the active length "
                f"({(self._hi - self._lo) / 2.0!r} m)"
            )
        object.__setattr__(self, "taper", taper)

    def evaluate(self, x: Any) -> Triple:
        """Irregularity and its x-derivatives at positions x.

        Parameters
        ----------
        x : float or array_like
            Positions along the deck, m (any shape).

        Returns
        -------
        r, dr_dx, d2r_dx2 : ndarray
            Same shape as ``x``; units m, -, 1/m. Zero outside the active range.
        """
        x = np.asarray(x, dtype=float)
        shape = x.shape
        flat = x if x.ndim == 1 else x.reshape(-1)  # 1-D inside, so 0-d input works too
        if flat.size == 0:
            return np.zeros(shape), np.zeros(shape), np.zeros(shape)
        profile = self._tapered if self.taper > 0.0 else self._raw
        # the same rounding allowance at the ends as the deck interpolation (bridge.py)
        lo, hi = self._lo - END_TOLERANCE, self._hi + END_TOLERANCE
        if lo <= flat.min() and flat.max() <= hi:  # common case: all on the bridge
            r, r1, r2 = profile(flat)
        else:
            inside = (flat >= lo) & (flat <= hi)
            r, r1, r2 = np.zeros(flat.size), np.zeros(flat.size), np.zeros(flat.size)
            if inside.any():
                r[inside], r1[inside], r2[inside] = profile(flat[inside])
        if x.ndim == 1:
            return r, r1, r2
        return r.reshape(shape), r1.reshape(shape), r2.reshape(shape)

    def _tapered(self, x: np.ndarray) -> Triple:
        r, r1, r2 = self._raw(x)
        # w = w_start * w_end, product rule for the derivatives of w r.
        ws, dws, d2ws = _smoothstep((x - self._lo) / self.taper)
        we, dwe, d2we = _smoothstep((self._hi - x) / self.taper)
        inv = 1.0 / self.taper
        w = ws * we
        dw = (dws * we - ws * dwe) * inv
        d2w = (d2ws * we - 2.0 * dws * dwe + ws * d2we) * inv * inv
        return w * r, dw * r + w * r1, d2w * r + 2.0 * dw * r1 + w * r2


# ---------------------------------------------------------------------------------------------
# Piecewise polynomial evaluation (shared by the PSD and file kinds)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Piecewise:
    """Piecewise polynomial in local t = x - b[i] with value, 1st and 2nd derivative tables.

    ``coef[i, k]`` is the coefficient of ``t**k`` on interval i (ascending powers).
    """

    breaks: np.ndarray
    coef: np.ndarray
    uniform: bool
    _table: np.ndarray = field(init=False, repr=False)
    _powers: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n, d = self.coef.shape
        k = np.arange(d)
        # Value, 1st and 2nd derivative coefficients, zero-padded to one degree, in one
        # (n, d, 3) table: a single gather and one Horner pass give all three (hot path).
        table = np.zeros((n, d, 3))
        table[:, :, 0] = self.coef
        table[:, : d - 1, 1] = self.coef[:, 1:] * k[1:]
        table[:, : d - 2, 2] = self.coef[:, 2:] * (k[2:] * k[1:-1])
        object.__setattr__(self, "_table", table)
        object.__setattr__(self, "_powers", np.arange(d, dtype=float)[None, :])

    def __call__(self, x: np.ndarray) -> Triple:
        n = self.coef.shape[0]
        if self.uniform:
            b0 = self.breaks[0]
            idx = ((x - b0) * (n / (self.breaks[-1] - b0))).astype(np.intp)
        else:
            idx = np.searchsorted(self.breaks, x, side="right") - 1
        np.minimum(idx, n - 1, out=idx)
        np.maximum(idx, 0, out=idx)
        t = x - self.breaks[idx]
        # Powers of t times the gathered coefficients: one batched product for all three.
        out = (t[:, None, None] ** self._powers @ self._table[idx])[:, 0]
        return out[:, 0], out[:, 1], out[:, 2]


def _quintic_hermite(x: np.ndarray, y: np.ndarray, dy: np.ndarray, d2y: np.ndarray) -> np.ndarray:
    """Coefficients (ascending, local t) of the C2 quintic matching y, y', y'' at both nodes."""
    h = np.diff(x)
    y0, y1, d0, d1, s0, s1 = y[:-1], y[1:], dy[:-1], dy[1:], d2y[:-1], d2y[1:]
    # Remainders after the Taylor part at the left node, then the standard 3x3 solve.
    e0 = y1 - y0 - d0 * h - 0.5 * s0 * h * h
    e1 = (d1 - d0 - s0 * h) * h
    e2 = (s1 - s0) * h * h
    c3 = (10.0 * e0 - 4.0 * e1 + 0.5 * e2) / h**3
    c4 = (-15.0 * e0 + 7.0 * e1 - e2) / h**4
    c5 = (6.0 * e0 - 3.0 * e1 + 0.5 * e2) / h**5
    return np.column_stack([y0, d0, 0.5 * s0, c3, c4, c5])


# ---------------------------------------------------------------------------------------------
# Simple kinds
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class NoIrregularity(_OnBridge):
    """Smooth rail: r = 0 everywhere."""

    x_start: float
    x_end: float
    taper: float = 0.0

    def __post_init__(self) -> None:
        xs, xe = _check_range(self.x_start, self.x_end)
        for k, v in (("x_start", xs), ("x_end", xe), ("_lo", xs), ("_hi", xe)):
            object.__setattr__(self, k, v)
        self._check_taper()

    def evaluate(self, x: Any) -> Triple:
        shape = np.shape(x)
        return np.zeros(shape), np.zeros(shape), np.zeros(shape)

    def _raw(self, x: np.ndarray) -> Triple:
        return np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)


@dataclass(frozen=True, eq=False)
class SineIrregularity(_OnBridge):
    """Sinusoidal profile ``r = A sin(2 pi x / L + phase)`` on the bridge (section 5).

    Parameters
    ----------
    amplitude : float
        A, m (any finite value; the paper uses 0.005).
    wavelength : float
        L, m (> 0; the paper uses 11.5).
    x_start, x_end : float
        Bridge extent, m; x is the global deck coordinate (not measured from x_start).
    phase : float, default 0
        Phase, rad.
    taper : float, default 0
        End ramp length, m (see module docstring).

    Notes
    -----
    Without a taper r jumps at ``x_end`` unless ``x_end`` falls on a zero of the sine.
    """

    amplitude: float
    wavelength: float
    x_start: float
    x_end: float
    phase: float = 0.0
    taper: float = 0.0

    def __post_init__(self) -> None:
        xs, xe = _check_range(self.x_start, self.x_end)
        set_ = object.__setattr__
        set_(self, "amplitude", _real("amplitude", self.amplitude))
        set_(self, "wavelength", _positive("wavelength", self.wavelength))
        set_(self, "phase", _real("phase", self.phase))
        for k, v in (("x_start", xs), ("x_end", xe), ("_lo", xs), ("_hi", xe)):
            set_(self, k, v)
        self._check_taper()

    def _raw(self, x: np.ndarray) -> Triple:
        k = 2.0 * math.pi / self.wavelength
        arg = k * x + self.phase
        s, c = np.sin(arg), np.cos(arg)
        a = self.amplitude
        return a * s, (a * k) * c, (-a * k * k) * s


# ---------------------------------------------------------------------------------------------
# Spectra
# ---------------------------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------------------------
# Random profile from a PSD
# ---------------------------------------------------------------------------------------------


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
    taper : float, default 0
        End ramp length, m.
    """

    spectrum: Any
    seed: int
    x_start: float
    x_end: float
    wavelength_min: float = 1.0
    wavelength_max: float = 80.0
    n_components: int | None = None
    points_per_wavelength: int = 8
    taper: float = 0.0
    amplitudes: np.ndarray = field(init=False, repr=False)
    wavenumbers: np.ndarray = field(init=False, repr=False)
    phases: np.ndarray = field(init=False, repr=False)
    _poly: _Piecewise = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        xs, xe = _check_range(self.x_start, self.x_end)
        for k, v in (("x_start", xs), ("x_end", xe), ("_lo", xs), ("_hi", xe)):
            set_(self, k, v)
        self._check_taper()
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
        """Nominal variance ``sum a_k^2 / 2`` of the profile (before any taper), m^2."""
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


# ---------------------------------------------------------------------------------------------
# Measured profile from a file
# ---------------------------------------------------------------------------------------------


def read_profile(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a measured profile: two columns x (m) and r (m).

    Columns are separated by a comma or whitespace; an optional header on the first non-empty
    line, blank lines and ``#`` comments are skipped. x must be finite and strictly increasing
    and r finite; at least two rows are needed.

    Raises
    ------
    ValueError
        Naming the file, and the line and column of the problem.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"irregularity file {str(p)!r}: cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ValueError(f"irregularity file {str(p)!r}: not a UTF-8 text file") from None
    xs: list[float] = []
    rs: list[float] = []
    seen_content = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")] if "," in line else line.split()
        first = not seen_content
        seen_content = True
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if first:
                continue  # a header line
            bad = next(i for i, c in enumerate(cells) if not _is_float(c))
            raise ValueError(
                f"irregularity file {str(p)!r}, line {lineno}, column {bad + 1}: "
                f"{cells[bad]!r} is not a number"
            ) from None
        if len(values) != 2:
            raise ValueError(
                f"irregularity file {str(p)!r}, line {lineno}: expected 2 columns (x in m, r in m), "
                f"got {len(values)}"
            )
        for col, (label, v) in enumerate((("x", values[0]), ("r", values[1])), start=1):
            if not math.isfinite(v):
                raise ValueError(
                    f"irregularity file {str(p)!r}, line {lineno}, column {col}: {label} = {v!r} is not finite"
                )
        if xs and values[0] <= xs[-1]:
            raise ValueError(
                f"irregularity file {str(p)!r}, line {lineno}, column 1: x = {values[0]!r} m is not greater "
                f"than the previous x = {xs[-1]!r} m (x must be strictly increasing)"
            )
        xs.append(values[0])
        rs.append(values[1])
    if len(xs) < 2:
        raise ValueError(f"irregularity file {str(p)!r}: expected at least 2 data rows (x, r), got {len(xs)}")
    return np.array(xs), np.array(rs)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@dataclass(frozen=True, eq=False)
class FileIrregularity(_OnBridge):
    """Measured profile from a two-column file, interpolated by a cubic spline.

    The profile acts where the file's x range overlaps the bridge ``[x_start, x_end]``; elsewhere
    r = 0. r' and r'' are the spline's derivatives (not-a-knot end conditions).

    Parameters
    ----------
    path : str or Path
        The file (see :func:`read_profile` for the format).
    x_start, x_end : float
        Bridge extent, m.
    taper : float, default 0
        End ramp length, m, at the ends of the active range.
    """

    path: Any
    x_start: float
    x_end: float
    taper: float = 0.0
    x_data: np.ndarray = field(init=False, repr=False)
    r_data: np.ndarray = field(init=False, repr=False)
    _poly: _Piecewise = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        xs, xe = _check_range(self.x_start, self.x_end)
        set_(self, "x_start", xs)
        set_(self, "x_end", xe)
        x, r = read_profile(self.path)
        lo, hi = max(xs, x[0]), min(xe, x[-1])
        if hi <= lo:
            raise ValueError(
                f"irregularity file {str(self.path)!r}: x range [{x[0]!r}, {x[-1]!r}] m does not overlap "
                f"the bridge [{xs!r}, {xe!r}] m"
            )
        set_(self, "_lo", lo)
        set_(self, "_hi", hi)
        self._check_taper()
        for arr in (x, r):
            arr.setflags(write=False)
        set_(self, "x_data", x)
        set_(self, "r_data", r)
        spline = CubicSpline(x, r)
        # CubicSpline stores descending powers in (x - x_i): flip to ascending per interval.
        set_(self, "_poly", _Piecewise(spline.x, np.ascontiguousarray(spline.c[::-1].T), uniform=False))

    def _raw(self, x: np.ndarray) -> Triple:
        return self._poly(x)


# ---------------------------------------------------------------------------------------------
# Registry and factory
# ---------------------------------------------------------------------------------------------

#: Irregularity kinds: ``kind -> class(x_start=..., x_end=..., **params)``.
IRREGULARITIES: dict[str, type] = {
    "none": NoIrregularity,
    "sine": SineIrregularity,
    "psd": PSDIrregularity,
    "file": FileIrregularity,
}

_PARAMS = {
    "none": {"taper"},
    "sine": {"amplitude", "wavelength", "phase", "taper"},
    "psd": {"spectrum", "seed", "wavelength_min", "wavelength_max", "n_components", "points_per_wavelength", "taper"},
    "file": {"path", "taper"},
}
_REQUIRED = {"none": set(), "sine": {"amplitude", "wavelength"}, "psd": {"spectrum", "seed"}, "file": {"path"}}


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
    unknown = sorted(set(params) - _PARAMS[kind])
    if unknown:
        raise ValueError(f"irregularity {kind!r}: unknown parameters {unknown}; expected {sorted(_PARAMS[kind])}")
    missing = sorted(_REQUIRED[kind] - set(params))
    if missing:
        raise ValueError(f"irregularity {kind!r}: missing parameters {missing}")
    return IRREGULARITIES[kind](x_start=x_start, x_end=x_end, **params)
