"""Measured rail profiles from a two-column file (the ``file`` irregularity)."""
from __future__ import annotations

import math
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from .irregularity import Triple, _check_range, _OnBridge, _Piecewise

__all__ = ["read_profile", "FileIrregularity"]

#: Largest profile file read (bytes) and most rows: far beyond a measured profile of a bridge.
MAX_PROFILE_BYTES = 50_000_000
MAX_PROFILE_ROWS = 1_000_000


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
        if not stat.S_ISREG(p.stat().st_mode):
            raise ValueError(f"irregularity file {str(p)!r}: not a regular file")
        with open(p, "rb") as fh:
            data = fh.read(MAX_PROFILE_BYTES + 1)
        if len(data) > MAX_PROFILE_BYTES:
            raise ValueError(f"irregularity file {str(p)!r}: larger than {MAX_PROFILE_BYTES // 1_000_000} MB")
        text = data.decode("utf-8")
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
            # the cell is not echoed: the file may not be a profile at all
            raise ValueError(
                f"irregularity file {str(p)!r}, line {lineno}, column {bad + 1}: not a number "
                f"(expected columns x, r in m)"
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
        if len(xs) > MAX_PROFILE_ROWS:
            raise ValueError(f"irregularity file {str(p)!r}: more than {MAX_PROFILE_ROWS} rows")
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
    """Measured profile from a two-column file, interpolated between its points.

    The profile acts where the file's x range overlaps the bridge ``[x_start, x_end]``; elsewhere
    r = 0.

    Parameters
    ----------
    path : str or Path
        The file (see :func:`read_profile` for the format).
    x_start, x_end : float
        Bridge extent, m.
    interpolation : {"cubic", "linear"}
        ``"cubic"`` (default): a cubic spline with not-a-knot ends, for a densely sampled
        measured profile; r' and r'' are the spline's. ``"linear"``: straight lines between the
        points, for a profile given by its corners (a ramp, a dip, a joint), which a spline
        would over- and undershoot; r' is the slope of each segment and r'' = 0.
    """

    path: Any
    x_start: float
    x_end: float
    interpolation: str = "cubic"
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
                f"irregularity file {str(self.path)!r}: x range [{float(x[0])!r}, {float(x[-1])!r}] m does not overlap "
                f"the bridge [{xs!r}, {xe!r}] m"
            )
        set_(self, "_lo", lo)
        set_(self, "_hi", hi)
        set_(self, "_poly", _Piecewise(x, _interpolant(x, r, self.interpolation), uniform=False))

    def _raw(self, x: np.ndarray) -> Triple:
        return self._poly(x)


#: Interpolations of a profile file.
INTERPOLATIONS = ("cubic", "linear")


def _interpolant(x: np.ndarray, r: np.ndarray, kind: str) -> np.ndarray:
    """Ascending-power coefficients in the local ``t = x - x_i`` of each interval, (n - 1, degree + 1)."""
    if kind == "linear":
        return np.column_stack([r[:-1], np.diff(r) / np.diff(x)])
    if kind == "cubic":
        spline = CubicSpline(x, r)
        # CubicSpline stores descending powers in (x - x_i): flip to ascending per interval.
        return np.ascontiguousarray(spline.c[::-1].T)
    raise ValueError(f"interpolation = {kind!r}: expected one of {list(INTERPOLATIONS)}")
