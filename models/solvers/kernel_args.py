"""The named arguments of the compiled coupled step (:mod:`~trainbridge.models.solvers.coupled_kernels`).

numba compiles attribute access on named tuples, so the kernels read ``bridge.Zdd`` or
``veh.K_ul`` rather than the n-th entry of an anonymous tuple. The contact law's and the active
set's tuples are :mod:`~trainbridge.models.contact.compiled`'s.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from ..bridge.banded import BandCholesky
from ..bridge.linear import DECK_END_TOLERANCE
from ..contact.compiled import CSR, StepCoefficients
from ..integrators import Newmark


class Motion(NamedTuple):
    """A state: displacement (m), velocity (m/s), acceleration (m/s^2) of every DOF, overwritten
    by the kernels."""

    d: np.ndarray
    v: np.ndarray
    a: np.ndarray


class BridgeArrays(NamedTuple):
    """The bridge's constants (``n`` DOFs, ``n_dd`` DOFs on deck space).

    Attributes
    ----------
    mc : CSR
        ``[M C]`` (n, 2n).
    band, perm : ndarray
        Band Cholesky factor of the permuted ``Keff`` (row j: column j of LAPACK's storage; a
        modal bridge's is diagonal, one column) and its permutation.
    Zdd : ndarray (n_dd + 1, n_dd + 1)
        ``Keff^-1`` on deck space, padded with a zero row and column.
    ZT : ndarray (n_dd, n)
        ``Keff^-1`` from deck space to every DOF, one deck DOF a row.
    deck : CSR
        (n_dd + 1, n): the deck-space values of a state, a unit entry a row for the full model,
        the mode shapes for a modal bridge (whose state is modal and ``n`` its modes).
    """

    mc: CSR
    band: np.ndarray
    perm: np.ndarray
    Zdd: np.ndarray
    ZT: np.ndarray
    deck: CSR


class VehicleArrays(NamedTuple):
    """The vehicles' blocks (block diagonal, one block per vehicle) that the contact law and the
    recovery of the upper DOFs use (eqs. 23-30, condensed).

    Attributes
    ----------
    static : ndarray (na,)
        Static wheel loads, N.
    M_uu, C_uu, C_lu, P, Ku_inv, C_ul, K_ul : CSR
        The upper DOFs' mass and damping, the damping from upper DOFs to wheels, the history's
        load on the wheels, the inverse effective stiffness of the upper DOFs, and the damping
        and stiffness from the wheels to the upper DOFs.
    """

    static: np.ndarray
    M_uu: CSR
    C_uu: CSR
    C_lu: CSR
    P: CSR
    Ku_inv: CSR
    C_ul: CSR
    K_ul: CSR


class StepRows(NamedTuple):
    """Per step of a block (``m`` rows) where the wheels are.

    Attributes
    ----------
    dd : ndarray of int64 (m, na, 4)
        Deck-space index of each wheel's DOFs (``n_dd`` if restrained or off the deck).
    window : ndarray of int64 (m, 2)
        The window ``[lo, hi)`` of deck space they lie in.
    S : ndarray (m, 3, na, 4)
        ``N_b, N_b', N_b''`` there (zero where not valid).
    r, r1, r2 : ndarray (m, na)
        Irregularity, slope and curvature under the wheels (m, -, 1/m).
    load : ndarray (m, na)
        The irregularity's load on the contact law, N.
    """

    dd: np.ndarray
    window: np.ndarray
    S: np.ndarray
    r: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    load: np.ndarray


class Meter(NamedTuple):
    """The modes a deck-acceleration meter follows (``Nm`` of them, possibly none).

    With classical damping the modal coordinates obey their own Newmark steps under the wheel
    loads ``-N_b^T F``, exactly, so they cost a few products per step.

    Attributes
    ----------
    shapes : ndarray (Nm, n_dd + 1)
        Their shapes on deck space (zero pad column).
    keff, damping : ndarray (Nm,)
        ``w^2 + ca + cv c`` and ``c = 2 zeta w`` (1/s^2, 1/s).
    q, qd, qdd : ndarray (Nm,)
        Their state, overwritten.
    """

    shapes: np.ndarray
    keff: np.ndarray
    damping: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class BlockOut(NamedTuple):
    """What a block records at the end of each of its ``m`` steps: contact forces ``F`` (m, na;
    N), bridge displacements ``d`` (m, n; m, or modal) and the meter's accelerations ``acc``
    (m, Nm; 1/s^2, mass-normalised)."""

    F: np.ndarray
    d: np.ndarray
    acc: np.ndarray


class Wheels(NamedTuple):
    """The wheels of unilateral contact.

    Attributes
    ----------
    air : ndarray of int8 (na,)
        In the air; overwritten step by step.
    motion : ndarray (3, na)
        Each wheel's ``z, zd, zdd`` (m, m/s, m/s^2), overwritten.
    air_out : ndarray of int8 (>= m, na)
        The wheels in the air over each step of the block.
    unsettled : ndarray of int8 (>= m,)
        1 for a step whose active set had not settled after the last solve allowed.
    impulse_out : ndarray (>= m, na)
        Each wheel's landing impulse ``m_w (zd_rail - v)`` in each step, N s (0 but where it lands).
    """

    air: np.ndarray
    motion: np.ndarray
    air_out: np.ndarray
    unsettled: np.ndarray
    impulse_out: np.ndarray


class BlockWork(NamedTuple):
    """Work space of a block: the bridge's histories (``hah = [ha, hv]``), right-hand side,
    ``d*``, correction and band-solve vector (n); the vehicles' histories and ``hu`` (nu); the
    contact law's ``F0``; the compliance's work ``Y``, ``Yt``, ``u``; ``Q``, ``P3`` and the deck
    values ``dv``; the contact system ``S``, ``rhsF``; the forces and wheel motion ``F, z, zd``."""

    hah: np.ndarray
    ha: np.ndarray
    hv: np.ndarray
    rhs: np.ndarray
    d_star: np.ndarray
    corr: np.ndarray
    work: np.ndarray
    haq: np.ndarray
    hvq: np.ndarray
    hu: np.ndarray
    F0: np.ndarray
    Y: np.ndarray
    Yt: np.ndarray
    u: np.ndarray
    Q: np.ndarray
    P3: np.ndarray
    dv: np.ndarray
    S: np.ndarray
    rhsF: np.ndarray
    F: np.ndarray
    z: np.ndarray
    zd: np.ndarray


class DeckArrays(NamedTuple):
    """The deck's elements for the interpolation under the wheels (eq. 15).

    Attributes
    ----------
    ends : ndarray (n_deck, 2)
        Element ends, m, ascending.
    index : ndarray of int64 (n_deck, 4)
        Reduced DOFs of each element's ``w, theta`` at both ends (``n`` if restrained).
    dmap : ndarray of int64 (n + 1,)
        Reduced DOF -> deck-space index (``n_dd`` for a DOF not on deck space).
    n : int
        Reduced DOFs.
    tol : float
        How far past the deck's ends a wheel still counts as on it, m.
    """

    ends: np.ndarray
    index: np.ndarray
    dmap: np.ndarray
    n: int
    tol: float


class History(NamedTuple):
    """What the step of a start state carries: ``hv`` (m/s), ``ha`` (m/s^2) and the displacement
    under no contact force ``d_star`` (m), of every DOF (or mode)."""

    hv: np.ndarray
    ha: np.ndarray
    d_star: np.ndarray


class Axles(NamedTuple):
    """The wheels of a partitioned bridge step: positions ``x`` (m), speeds (m/s), wheelset masses
    ``m_w`` (kg) and the irregularity ``r, r1, r2`` under them (m, -, 1/m), each (na,)."""

    x: np.ndarray
    speed: np.ndarray
    m_w: np.ndarray
    r: np.ndarray
    r1: np.ndarray
    r2: np.ndarray


class ContactFactors(NamedTuple):
    """The step's wheelset contact system factored, for ``na`` wheels: ``H`` (3, na, na) the ``z,
    zd, zdd`` rows of the contact compliance per unit contact force (m/N, m/(N s), m/(N s^2)),
    ``lu`` (na, na) the LU factors of ``S = I + m_w H[2]`` (unit lower triangle below the
    diagonal), ``piv`` (na,) int64 its row exchanges in order, ``b`` (4 na,) the rail motion
    under no contact force ``z0, zd0, e`` (m, m/s, m/s^2) and ``m_w e`` (N)."""

    H: np.ndarray
    lu: np.ndarray
    piv: np.ndarray
    b: np.ndarray

    @classmethod
    def of(cls, na: int) -> ContactFactors:
        return cls(np.empty((3, na, na)), np.empty((na, na)), np.empty(na, dtype=np.int64), np.empty(4 * na))


class Flight(NamedTuple):
    """The wheelsets of a unilateral partitioned step: masses ``m_w`` (kg), which were in the air at
    the start of the step (``start``, bool) and the integrator's history of each one's own
    start-of-step state ``hv`` (m/s), ``ha`` (m/s^2); each (na,)."""

    m_w: np.ndarray
    start: np.ndarray
    hv: np.ndarray
    ha: np.ndarray


class FlightCoefficients(NamedTuple):
    """The integrator's ``zdd = ca z + ha``, ``zd = cv z + hv`` (``ca`` 1/s^2, ``cv`` 1/s) and the
    step ``h`` (s), for the wheels of a unilateral partitioned step."""

    ca: float
    cv: float
    h: float


class SettleWork(NamedTuple):
    """Work space of the unilateral step's active-set passes for ``na`` wheels: the wheels on the
    rail ``on`` (int64), the right-hand side, the rail's ``z, zd`` under every wheel (2 na), the
    Jacobian's transposed unknown ``T`` (na, 2 na), and the wheels switched and asking to."""

    on: np.ndarray
    rhs: np.ndarray
    rail: np.ndarray
    T: np.ndarray
    switched: np.ndarray
    change: np.ndarray

    @classmethod
    def of(cls, na: int) -> SettleWork:
        return cls(np.empty(na, dtype=np.int64), np.empty(na), np.empty(2 * na), np.empty((na, 2 * na)),
                   np.zeros(na, dtype=np.bool_), np.zeros(na, dtype=np.bool_))


class MapWork(NamedTuple):
    """Work space of the partitioned bridge step for ``na`` wheels: the deck rows of one step
    (``dd, S, window`` as :class:`StepRows` with one row), the compliance's ``Y, Yt, Q``, the deck
    values ``dv``, ``P3``, the compliance rows per unit force ``H`` (3, na, na), the contact
    matrix ``M``, the right-hand side ``rhs`` and the gathered loads ``u``."""

    dd: np.ndarray
    S: np.ndarray
    window: np.ndarray
    Y: np.ndarray
    Yt: np.ndarray
    Q: np.ndarray
    dv: np.ndarray
    P3: np.ndarray
    H: np.ndarray
    M: np.ndarray
    rhs: np.ndarray
    u: np.ndarray

    @classmethod
    def of(cls, na: int, n_dd: int) -> MapWork:
        e = np.empty
        return cls(e((1, na, 4), dtype=np.int64), e((1, 3, na, 4)), e((1, 2), dtype=np.int64), e((na, n_dd + 1)),
                   e((n_dd + 1, na)), e((3, na, na)), e((n_dd + 1, 3)), e((3, na, 3)), e((3, na, na)), e((na, na)),
                   e(na), e(n_dd + 1))


class Correction(NamedTuple):
    """The point-load correction of nodal section forces
    (:class:`~trainbridge.models.bridge.responses.PointLoadCorrection`): corrected response rows
    (int64), their element's ends ``span`` (n_c, 2; m), Hermite column (int64) and sign."""

    rows: np.ndarray
    span: np.ndarray
    column: np.ndarray
    sign: np.ndarray

    @classmethod
    def of(cls, correction) -> Correction:
        return cls(correction.rows.astype(np.int64), np.ascontiguousarray(correction.span, dtype=float).reshape(-1, 2),
                   correction.column.astype(np.int64), np.ascontiguousarray(correction.sign, dtype=float))


def csr_arrays(A) -> CSR:
    """``A`` (dense or sparse) without its zeros as the kernels' :class:`CSR`."""
    A = sp.csr_matrix(A, dtype=float)
    A.eliminate_zeros()
    return CSR(A.indptr.astype(np.int64), A.indices.astype(np.int64), np.ascontiguousarray(A.data))


def compiles(op, scheme) -> bool:
    """Whether a step of operator ``op`` with integrator ``scheme`` can be compiled: Newmark, and a
    band factor of ``Keff`` (or a modal bridge, whose effective matrix is diagonal)."""
    return isinstance(scheme, Newmark) and (op.modal or isinstance(op.lu, BandCholesky))


def step_coefficients(scheme, op, speed: float) -> StepCoefficients:
    """The :class:`StepCoefficients` of ``op`` (its ``ca, cv, h``) stepped by ``scheme`` at ``speed`` (m/s).

    The integrator's history is linear in ``(d, v, a)``: its coefficients from unit states.
    """
    one, zero = np.ones(1), np.zeros(1)
    cols = [scheme.history(*(one if i == j else zero for j in range(3)), op.h) for i in range(3)]
    return StepCoefficients(float(op.ca), float(op.cv), float(speed), float(op.h),
                            *(float(c[1][0]) for c in cols), *(float(c[0][0]) for c in cols))


def bridge_arrays(op) -> BridgeArrays:
    """The :class:`BridgeArrays` of a bridge operator (full or modal; see :func:`compiles`)."""
    if op.modal:  # a diagonal effective matrix: a band of width zero
        band, perm = np.sqrt(op.keff)[:, None].copy(), np.arange(op.n, dtype=np.int64)
    else:
        band, perm = np.ascontiguousarray(op.lu.factor.T), op.lu.perm.astype(np.int64)
    f = np.ascontiguousarray
    return BridgeArrays(csr_arrays(op.history_matrix), band, perm, f(op.Zdd), f(op.Zfull[:, : op.n_dd].T),
                        csr_arrays(op.deck_map()))


def deck_arrays(bridge, dmap: np.ndarray) -> DeckArrays:
    """The :class:`DeckArrays` of a linear bridge with deck-space map ``dmap``."""
    return DeckArrays(np.ascontiguousarray(bridge.deck_ends, dtype=float), bridge.deck_index.astype(np.int64),
                      dmap.astype(np.int64), int(bridge.n), DECK_END_TOLERANCE)
