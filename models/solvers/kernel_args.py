"""The named arguments of the compiled coupled step (:mod:`~trainbridge.models.solvers.coupled_kernels`).

numba compiles attribute access on named tuples, so the kernels read ``bridge.Zdd`` or
``veh.K_ul`` rather than the n-th entry of an anonymous tuple. The contact law's and the active
set's tuples are :mod:`~trainbridge.models.contact.compiled`'s.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..contact.compiled import CSR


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
