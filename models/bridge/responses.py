"""Response recovery: section forces, deflections and cable tensions as linear maps of the DOFs.

Every monitored response is a row ``r`` with ``response = r @ d`` for the reduced displacement
``d`` measured from the dead-load state, so a whole history is one sparse product.

Sign conventions (README): deflection upward positive (a sagging deck reads negative), bending
moment sagging positive (``M = EI v''`` in the element's local axes, for the deck: tension at the
bottom), shear ``V = dM/dx``, axial force and cable tension positive in tension.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .elements import hermite, rotation
from .linear import LinearBridge
from .structure import MonitorPoint

QUANTITIES = {"deflection": "m", "moment": "N m", "shear": "N", "axial": "N", "tension": "N"}


@dataclass(frozen=True)
class Response:
    """One monitored response.

    Attributes
    ----------
    quantity : str
        One of ``deflection``, ``moment``, ``shear``, ``axial`` (at a section) or ``tension``
        (of a cable).
    name : str
        Section name, or ``cable<N>`` for cable tensions.
    element : int
        Element index.
    xi : float
        Position along the element (fraction of its length).
    """

    quantity: str
    name: str
    element: int
    xi: float = 0.0

    @property
    def key(self) -> str:
        return f"{self.quantity}:{self.name}"

    @property
    def unit(self) -> str:
        return QUANTITIES[self.quantity]


def section_responses(point: MonitorPoint, quantities=("deflection", "moment")) -> list[Response]:
    """Responses of the given quantities at a named section."""
    for q in quantities:
        if q not in QUANTITIES or q == "tension":
            raise ValueError(f"unknown section quantity {q!r}, expected one of deflection, moment, shear, axial")
    return [Response(q, point.name, point.element, point.xi) for q in quantities]


def cable_response(bridge: LinearBridge, number: int) -> Response:
    """Tension response of cable ``number``."""
    return Response("tension", f"cable{number}", bridge.structure.cable_element(number))


def response_row(bridge: LinearBridge, r: Response, coords: np.ndarray | None = None) -> np.ndarray:
    """Dense row over the reduced DOFs such that ``row @ d`` is the response (SI units)."""
    s = bridge.structure
    X = s.coords if coords is None else coords
    e = r.element
    i, j = s.conn[e]
    d = X[j] - X[i]
    L = float(np.hypot(*d))
    c, sn = d / L
    dofs = s.element_dofs(e)
    Tr = rotation(c, sn)
    w = np.zeros(6)  # weights on the local DOFs [u_i, v_i, phi_i, u_j, v_j, phi_j]
    if r.quantity == "tension":
        if s.kind[e] != "cable":
            raise ValueError(f"tension is for cables; element {e} is a {s.kind[e]}")
        E = bridge_cable_modulus(bridge, e)
        w[0], w[3] = -E * s.A[e] / L, E * s.A[e] / L
    else:
        if s.kind[e] != "beam":
            raise ValueError(f"{r.quantity} is for beam sections; element {e} is a cable")
        N, _, d2N = hermite(r.xi, L)
        EI = s.E[e] * s.I[e]
        bend = {1: 0, 2: 1, 4: 2, 5: 3}
        if r.quantity == "deflection":
            for k, col in bend.items():
                w[k] = N[col]
        elif r.quantity == "moment":
            for k, col in bend.items():
                w[k] = EI * d2N[col]
        elif r.quantity == "shear":
            d3 = np.array([12.0 / L**3, 6.0 / L**2, -12.0 / L**3, 6.0 / L**2])
            for k, col in bend.items():
                w[k] = EI * d3[col]
        elif r.quantity == "axial":
            w[0], w[3] = -s.E[e] * s.A[e] / L, s.E[e] * s.A[e] / L
        else:
            raise ValueError(f"unknown quantity {r.quantity!r}")
    row_full = np.zeros(s.n_dofs)
    row_full[dofs] = w @ Tr
    return np.asarray(bridge.T.T @ row_full).ravel()


def bridge_cable_modulus(bridge: LinearBridge, e: int) -> float:
    """Modulus the linear bridge uses for cable element ``e`` (Ernst modulus at dead load), Pa."""
    # recovered from the stiffness the bridge was linearised with: stored per element on the model
    return float(bridge.cable_modulus[e]) if bridge.cable_modulus is not None else float(bridge.structure.E[e])


def response_matrix(bridge: LinearBridge, responses: list[Response]) -> sp.csr_matrix:
    """Sparse ``R`` (n_responses x n) with ``R @ d`` the responses."""
    rows = [response_row(bridge, r, bridge.coords) for r in responses]
    if not rows:
        return sp.csr_matrix((0, bridge.n))
    return sp.csr_matrix(np.vstack(rows))


#: ``(Hermite column, sign)`` of the point-load correction of a section force at an element end:
#: per newton of downward force at ``xi`` inside the element it is ``sign * N[column](xi)``
#: (end forces ``k d - f_equivalent``; moment sagging positive, shear ``dM/dx``).
_CORRECTION = {("moment", 1.0): (3, 1.0), ("moment", 0.0): (1, -1.0), ("shear", 1.0): (2, -1.0), ("shear", 0.0): (0, 1.0)}


def correction_shape(bridge: LinearBridge, response: Response) -> tuple[int, int, float] | None:
    """``(deck position of the element, Hermite column, sign)`` of a response's point-load correction.

    None for the responses that take none (anything but a moment or a shear at an end of a deck
    element). The one description of the correction: :func:`point_load_correction`, the coupled
    solver's recorder and the bridge FMU all use it.
    """
    deck = np.flatnonzero(np.asarray(bridge.structure.deck_elements) == response.element)
    key = (response.quantity, float(response.xi))
    if len(deck) == 0 or key not in _CORRECTION:
        return None
    return (int(deck[0]), *_CORRECTION[key])


@dataclass(frozen=True)
class PointLoadCorrection:
    """The point-load correction of every corrected response of a list (one implementation).

    For each response that takes one (a moment or a shear at an end of a deck element, see
    :func:`correction_shape`), a downward force ``F`` at ``x`` strictly inside that element adds
    ``sign * N[column]((x - xa) / L) * F``. The coupled solver's recorder, the bridge FMU and the
    influence lines all go through this class.

    Attributes
    ----------
    rows : ndarray of int, (n_c,)
        Index of each corrected response in the response list.
    span : ndarray, (n_c, 2)
        Ends ``xa, xb`` of the response's deck element, m.
    column : ndarray of int, (n_c,)
        Hermite column of the correction.
    sign : ndarray, (n_c,)
        Its sign.
    """

    rows: np.ndarray
    span: np.ndarray
    column: np.ndarray
    sign: np.ndarray

    @classmethod
    def of(cls, bridge: LinearBridge, responses: list[Response]) -> PointLoadCorrection:
        shapes = [(i, correction_shape(bridge, r)) for i, r in enumerate(responses)]
        shapes = [(i, c) for i, c in shapes if c is not None]
        return cls(rows=np.array([i for i, _ in shapes], dtype=np.intp),
                   span=np.array([bridge.deck_ends[c[0]] for _, c in shapes], dtype=float).reshape(-1, 2),
                   column=np.array([c[1] for _, c in shapes], dtype=np.intp),
                   sign=np.array([c[2] for _, c in shapes], dtype=float))

    def __len__(self) -> int:
        return len(self.rows)

    def _shape(self, j: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(inside, N[column](x))`` of corrected response ``j`` at ``x``; None if no x is inside."""
        xa, xb = self.span[j]
        inside = (x > xa) & (x < xb)
        if not inside.any():
            return None
        L = xb - xa
        return inside, hermite((x - xa) / L, L)[0][..., self.column[j]]

    def add_to(self, out: np.ndarray, x: np.ndarray, F: np.ndarray) -> None:
        """Add the correction of forces ``F`` (N, downward positive) at ``x`` (m) to ``out`` in place.

        ``x`` and ``F`` have shape ``(..., n_wheels)`` and ``out`` ``(..., n_responses)``: one
        step, or a block of steps. All corrected responses are evaluated at once (the per-step
        cost of a partitioned bridge is the number of array operations, not their size).
        """
        if not len(self.rows):
            return
        x = np.asarray(x, dtype=float)
        xa, xb = self.span[:, :1], self.span[:, 1:]
        inside = (x[..., None, :] > xa) & (x[..., None, :] < xb)  # (..., n_c, m)
        *lead, c, w = np.nonzero(inside)  # few: the wheels on a corrected section's element
        if not len(c):
            return
        lead = tuple(lead)
        L = xb[c, 0] - xa[c, 0]
        N = _hermite_column((x[lead + (w,)] - xa[c, 0]) / L, L, self.column[c])
        acc = np.zeros(out.shape[:-1] + (len(self.rows),))
        np.add.at(acc, lead + (c,), N * np.asarray(F, dtype=float)[lead + (w,)])
        out[..., self.rows] += self.sign * acc

    def per_newton(self, x: np.ndarray, n_responses: int) -> np.ndarray:
        """Correction per newton of downward force at each position ``x`` (m), ``(n_responses, m)``."""
        out = np.zeros((n_responses, len(x)))
        for j, row in enumerate(self.rows):
            hit = self._shape(j, x)
            if hit is not None:
                inside, N = hit
                out[row, inside] = self.sign[j] * N[inside]
        return out


def _hermite_column(xi: np.ndarray, L: np.ndarray, column: np.ndarray) -> np.ndarray:
    """Column ``column`` of the Hermite functions ``N`` at ``xi`` (arrays that broadcast), as
    :func:`~trainbridge.models.bridge.elements.hermite` evaluates it."""
    x2 = xi * xi
    x3 = x2 * xi
    return np.choose(column, (1 - 3 * x2 + 2 * x3, L * (xi - 2 * x2 + x3), 3 * x2 - 2 * x3, L * (x3 - x2)))


def point_load_correction(bridge: LinearBridge, responses: list[Response], x: np.ndarray) -> np.ndarray:
    """Part of each response due to unit downward forces at ``x`` acting on the section's own element.

    The element-end moment and shear recovered from the nodal displacements (``EI v''``,
    ``EI v'''``) miss the fixed-end forces of a load inside that element; adding the
    ``f_end = k d - f_equivalent`` terms makes nodal section forces exact for point loads.
    Sections strictly inside an element keep the interpolated values.

    Returns
    -------
    ndarray (n_responses, m)
        Correction per newton of downward force at each position.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return PointLoadCorrection.of(bridge, responses).per_newton(x, len(responses))


def influence_lines(bridge: LinearBridge, responses: list[Response], x: np.ndarray) -> np.ndarray:
    """Static influence lines of a unit downward vertical force (1 N) moving along the deck.

    Parameters
    ----------
    bridge : LinearBridge
    responses : list of Response
    x : ndarray (m,)
        Load positions on the deck, m.

    Returns
    -------
    ndarray (n_responses, m)
        Response per newton of load at each position (unit of the response per N), including the
        point-load correction of nodal section forces.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    R = response_matrix(bridge, responses)
    lu = spla.splu(bridge.K.tocsc())
    W = lu.solve(np.asfortranarray(R.toarray().T))  # (n, n_resp): K^-1 R^T, K symmetric
    W = np.vstack([W, np.zeros((1, W.shape[1]))])  # padded row for restrained DOFs
    pts = bridge.deck_interpolation(x)
    index, N = pts.index, pts.N
    # response(x) = R K^-1 (-N(x)^T) + correction
    return -np.einsum("mk,mkr->rm", N, W[index]) + point_load_correction(bridge, responses, x)
