"""Beam presets: a simply supported beam and a continuous beam over several spans.

The deck lies along y = 0 from x = 0. Pinned at the left end, rollers (vertical restraint) at
every other support, so axial and bending behaviour are both determinate in x.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..bridge.structure import MonitorPoint, Structure, Support


def _check_positive(name: str, value: float) -> float:
    if not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def continuous_beam(
    spans: Sequence[float],
    elements: int | Sequence[int],
    E: float,
    I: float,
    A: float,
    mass_per_length: float,
    name: str = "continuous_beam",
) -> Structure:
    """A straight beam over ``len(spans)`` spans, each meshed with ``elements`` beam elements.

    Parameters
    ----------
    spans : sequence of float
        Span lengths, m.
    elements : int or sequence of int
        Elements per span (one number for all spans, or one per span).
    E, I, A : float
        Modulus (Pa), second moment of area (m^4), area (m^2).
    mass_per_length : float
        kg/m.

    Notes
    -----
    Sections named ``mid1``, ``mid2``, ... at the middle of each span (``mid`` for a single span)
    and ``support1`` ... over the interior supports.
    """
    if len(spans) == 0:
        raise ValueError("spans must list at least one span length")
    spans = [_check_positive(f"spans[{k}]", s) for k, s in enumerate(spans)]
    per = [elements] * len(spans) if isinstance(elements, (int, np.integer)) else list(elements)
    if len(per) != len(spans):
        raise ValueError(f"elements has {len(per)} entries, expected one per span ({len(spans)})")
    for k, n in enumerate(per):
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            raise ValueError(f"elements per span must be a positive integer, got {n!r}")
    for key, val in (("E", E), ("I", I), ("A", A), ("mass_per_length", mass_per_length)):
        _check_positive(key, val)
    xs = [0.0]
    support_x = [0.0]
    for s, n in zip(spans, per):
        x0 = xs[-1]
        xs.extend(x0 + s * np.arange(1, n + 1) / n)
        support_x.append(x0 + s)
    coords = np.column_stack([xs, np.zeros(len(xs))])
    ne = len(xs) - 1
    conn = np.column_stack([np.arange(ne), np.arange(1, ne + 1)])
    node_at = {round(x, 9): k for k, x in enumerate(xs)}
    supports = []
    for k, x in enumerate(support_x):
        node = node_at[round(x, 9)]
        supports.append(Support(node, (k == 0, True, False)))
    sections = []
    start = 0
    for k, n in enumerate(per):
        label = "mid" if len(spans) == 1 else f"mid{k + 1}"
        # the middle of the span: a node if n is even, the middle of an element if odd
        e = start + n // 2 - (1 if n % 2 == 0 else 0)
        sections.append(MonitorPoint(label, int(e), 1.0 if n % 2 == 0 else 0.5))
        if k < len(spans) - 1:
            sections.append(MonitorPoint(f"support{k + 1}", int(start + n - 1), 1.0))
        start += n
    return Structure(
        name=name,
        coords=coords,
        conn=conn,
        kind=("beam",) * ne,
        E=np.full(ne, float(E)),
        A=np.full(ne, float(A)),
        I=np.full(ne, float(I)),
        mass_per_length=np.full(ne, float(mass_per_length)),
        group=("deck",) * ne,
        cable_no=np.zeros(ne, dtype=int),
        supports=tuple(supports),
        deck_elements=np.arange(ne),
        sections=tuple(sections),
    )


def simple_beam(span: float, elements: int, E: float, I: float, A: float, mass_per_length: float) -> Structure:
    """A simply supported beam (pin at x = 0, roller at x = span); see :func:`continuous_beam`."""
    return continuous_beam([span], elements, E, I, A, mass_per_length, name="simple_beam")
