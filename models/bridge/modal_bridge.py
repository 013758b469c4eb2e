"""The bridge reduced to its lowest natural modes (``[bridge] reduction = "modal"``).

The linearised bridge ``M d'' + C d' + K d = -N_b^T F`` is projected on mass-normalised modes
``Phi`` of the dead-load state (``Phi^T M Phi = I``, ``Phi^T K Phi = Omega^2``). Rayleigh damping
``C = alpha M + beta K`` is diagonal in these coordinates, ``2 zeta_i w_i = alpha + beta w_i^2``,
so each mode is integrated on its own and the "factorisation" of the effective matrix is a
division. The deck still lives in deck space (its vertical and rotational DOFs in order along x):
a deck value is ``Phi_dd eta`` and the compliance on the deck is ``Phi_dd Keff_m^-1 Phi_dd^T``.

Which modes: ``modes = N`` (the N lowest) or ``cutoff_hz = F`` (all up to F Hz); by default
all modes up to the greatest of 30 Hz, 1.5 f0 and f3 (f0 and f3 the first and third frequencies
of the modes that move the deck vertically: a planar frame's axial modes do not count), the
rule of EN 1991-2 §6.4.6.5(4) for dynamic analyses of railway bridges.

Section forces near the wheels converge slowly with the number of modes: a wheel load excites
many high modes quasi-statically. The responses therefore carry a static correction (the mode
acceleration method): ``d = Phi eta + (K^-1 - Phi Omega^-2 Phi^T) f`` with ``f = -N_b^T F`` the
wheel loads, the exact static response of the truncated modes. The rail motion the wheels feel
is that of the retained modes alone.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..integrators import make_integrator
from .damping import VERTICAL_SHARE, damping_table, eurocode_cutoff_hz, vertical_mask
from .deck_table import deck_space
from .linear import LinearBridge
from .modal import natural_modes
from .operator import BridgeOperator

log = logging.getLogger(__name__)

#: The ways a bridge can be represented in a time integration.
REDUCTIONS = ("none", "modal")

__all__ = ["REDUCTIONS", "VERTICAL_SHARE", "ModalBasis", "ModalOperator", "Reduction", "damping_summary",
           "eurocode_cutoff_hz", "first_bending_hz", "make_operator", "modal_damping", "residual_responses",
           "vertical_modes"]

#: Up to this many DOFs all modes come from one dense eigensolution.
DENSE_MODES = 1500

_BASES: dict = {}  # (id(bridge), Reduction) -> (bridge, ModalBasis): the last few, per process
_BASES_LOCK = threading.Lock()


def vertical_modes(bridge: LinearBridge, shapes: np.ndarray) -> np.ndarray:
    """Which modes (columns of ``shapes``) move the deck vertically: the bending modes the
    Eurocode's f0 and f3 refer to, not the axial modes of a planar frame."""
    dof = bridge.deck_index[:, [0, 2]].ravel()
    return vertical_mask(shapes, np.unique(dof[dof < bridge.n]))


def first_bending_hz(bridge: LinearBridge) -> float:
    """The first natural frequency of a mode that moves the deck vertically, Hz (n0 of EN 1991-2).

    Read from the basis of the Eurocode cutoff (which holds at least three such modes), the same
    cached eigensolution the deck-acceleration meter of every run uses.
    """
    basis = ModalBasis.of(bridge, Reduction("modal"))
    vertical = vertical_modes(bridge, basis.shapes)
    return float(basis.freq_hz[vertical][0] if vertical.any() else basis.freq_hz[0])


@dataclass(frozen=True)
class Reduction:
    """How the bridge is represented: the full FE model or its lowest modes.

    Attributes
    ----------
    kind : str
        ``"none"`` (the full model) or ``"modal"``.
    modes : int or None
        Number of modes kept; or
    cutoff_hz : float or None
        keep all modes up to this frequency, Hz. Neither: the Eurocode cutoff.
    static_correction : bool
        Add the truncated modes' static response to the monitored responses.
    """

    kind: str = "none"
    modes: int | None = None
    cutoff_hz: float | None = None
    static_correction: bool = True

    def __post_init__(self) -> None:
        if self.kind not in REDUCTIONS:
            raise ValueError(f"reduction = {self.kind!r}: expected one of {', '.join(REDUCTIONS)}")
        if self.modes is not None and self.cutoff_hz is not None:
            raise ValueError("modes and cutoff_hz: expected at most one of them")
        if self.modes is not None and not (isinstance(self.modes, (int, np.integer)) and self.modes >= 1):
            raise ValueError(f"modes = {self.modes!r}: expected a whole number >= 1")
        if self.cutoff_hz is not None and not (np.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ValueError(f"cutoff_hz = {self.cutoff_hz!r}: expected a frequency > 0 Hz")

    @property
    def modal(self) -> bool:
        return self.kind == "modal"


@dataclass(frozen=True)
class ModalBasis:
    """The modes a modal bridge keeps.

    Attributes
    ----------
    freq_hz : ndarray (N,)
        Natural frequencies, Hz, ascending.
    shapes : ndarray (n, N)
        Mass-normalised mode shapes over the bridge's reduced DOFs.
    damping : ndarray (N,)
        ``alpha + beta w^2`` of each mode (``2 zeta w``), 1/s.
    cutoff_hz : float
        The frequency the modes were chosen by (the highest kept if chosen by number), Hz.
    """

    freq_hz: np.ndarray
    shapes: np.ndarray
    damping: np.ndarray
    cutoff_hz: float

    @property
    def omega(self) -> np.ndarray:
        return 2.0 * np.pi * self.freq_hz

    def summary(self, static_correction: bool) -> dict:
        """For a run's summary: number of modes, highest frequency and cutoff (Hz)."""
        return {"reduction": "modal", "modes": len(self.freq_hz), "highest_hz": float(self.freq_hz[-1]),
                "cutoff_hz": self.cutoff_hz, "static_correction": static_correction}

    @classmethod
    def of(cls, bridge: LinearBridge, reduction: Reduction) -> ModalBasis:
        key = (id(bridge), reduction)
        with _BASES_LOCK:
            hit = _BASES.get(key)
        if hit is not None and hit[0] is bridge:  # a study's runs share a bridge: one eigensolution
            return hit[1]
        n = bridge.n
        if reduction.modes is not None:
            f, phi = natural_modes(bridge.K, bridge.M, min(int(reduction.modes), n))
            cutoff = float(f[-1])
        else:
            count = n if n <= DENSE_MODES else min(n, 40)  # a small model: all modes in one dense solve
            while True:  # as many modes as lie below the cutoff
                f, phi = natural_modes(bridge.K, bridge.M, count)
                bending = f[vertical_modes(bridge, phi)]
                cutoff = (reduction.cutoff_hz if reduction.cutoff_hz is not None
                          else eurocode_cutoff_hz(bending if len(bending) else f))
                if (f[-1] > cutoff and (reduction.cutoff_hz is not None or len(bending) >= 3)) or count == n:
                    break
                count = min(n, 2 * count)
            keep = f <= cutoff
            keep[0] = True  # at least the first mode
            f, phi = f[keep], phi[:, keep]
        log.info("modal bridge: %d modes up to %.2f Hz (cutoff %.2f Hz)", len(f), f[-1], cutoff)
        basis = cls(freq_hz=f, shapes=np.ascontiguousarray(phi), damping=modal_damping(bridge, f),
                    cutoff_hz=float(cutoff))
        with _BASES_LOCK:  # Dask workers run tasks in threads
            while len(_BASES) >= 8:
                _BASES.pop(next(iter(_BASES)), None)
            _BASES[key] = (bridge, basis)  # the bridge is held, so its id stays its own
        return basis


def modal_damping(bridge: LinearBridge, freq_hz: np.ndarray) -> np.ndarray:
    """``2 zeta_i w_i`` of modes at ``freq_hz`` (Hz), 1/s: the code check's one ratio for every mode
    (``bridge.modal_ratio``), else the bridge's Rayleigh damping, ``alpha + beta w^2``."""
    w = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)
    if bridge.modal_ratio is not None:
        return 2.0 * bridge.modal_ratio * w
    alpha, beta = bridge.rayleigh
    return alpha + beta * w * w


def damping_summary(bridge: LinearBridge) -> dict:
    """The modes up to the Eurocode cutoff and the damping ratio each gets, for a run's summary
    (the eigensolution the deck-acceleration meter uses)."""
    basis = ModalBasis.of(bridge, Reduction("modal"))
    kind = "modal" if bridge.modal_ratio is not None else "rayleigh"
    out = damping_table(basis.freq_hz, vertical_modes(bridge, basis.shapes), basis.damping, kind)
    if bridge.modal_ratio is None:
        out["rayleigh"] = {"alpha_1_s": float(bridge.rayleigh[0]), "beta_s": float(bridge.rayleigh[1])}
    return {**out, "cutoff_hz": basis.cutoff_hz}


class _DiagonalFactor:
    """``A^-1 b`` of a diagonal matrix, with the solve interface of the other factors."""

    def __init__(self, diagonal: np.ndarray):
        self.diagonal = diagonal

    def solve(self, b: np.ndarray) -> np.ndarray:
        return b / (self.diagonal if b.ndim == 1 else self.diagonal[:, None])


class ModalOperator:
    """The effective modal matrix and the deck-space compliance of a modal bridge.

    The interface of :class:`~trainbridge.models.solvers.partitioned.BridgeOperator` over modal
    coordinates: states are ``(eta, eta', eta'')``, ``Zfull`` is ``Keff_m^-1 Phi_dd^T``
    (N, n_dd + 1), ``Zdd`` the deck compliance and :meth:`deck_values` the deck values of modal
    vectors.

    Parameters
    ----------
    bridge : LinearBridge
    h : float
        Step, s.
    integrator : str or object
    basis : ModalBasis
    reduction : Reduction
        The options the basis was chosen by (and whether responses get the static correction).
    """

    modal = True

    def __init__(self, bridge: LinearBridge, h: float, integrator, basis: ModalBasis,
                 reduction: Reduction = Reduction("modal")):
        self.bridge, self.basis, self.reduction = bridge, basis, reduction
        self.h = float(h)
        self.scheme = make_integrator(integrator)
        self.ca, self.cv = self.scheme.coefficients(self.h)
        w = basis.omega
        self.keff = w * w + self.ca + self.cv * basis.damping
        self.lu = _DiagonalFactor(self.keff)
        self.deck_dofs, self.dmap = deck_space(bridge)
        self.n_dd = len(self.deck_dofs)
        N = len(w)
        self.Phi_dd = np.vstack([basis.shapes[self.deck_dofs], np.zeros((1, N))])  # (n_dd + 1, N), padded
        self.Zfull = np.ascontiguousarray(self.Phi_dd.T / self.keff[:, None])  # (N, n_dd + 1)
        self.Zdd = self.Phi_dd @ self.Zfull  # (n_dd + 1, n_dd + 1)
        eye = sp.identity(N, format="csr")
        self.M, self.C = eye, sp.diags(basis.damping, format="csr")
        self._MC = sp.hstack([self.M, self.C]).tocsr()
        self._shape_max = np.abs(basis.shapes).max(axis=0)  # largest displacement of each mode, m per unit

    @property
    def history_matrix(self) -> sp.csr_matrix:
        """``[M C]`` (n, 2n): the history load ``M ha + C hv`` as one product with ``[ha; hv]``."""
        return self._MC

    @property
    def n(self) -> int:
        return len(self.keff)

    def history(self, state):
        """``(hv, ha, eta_star)``: histories and the modal displacement under no contact force."""
        d, v, a = state
        hv, ha = self.scheme.history(d, v, a, self.h)
        return hv, ha, -(ha + self.basis.damping * hv) / self.keff

    def deck_values(self, X: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """Deck-space values ``[lo, hi)`` of the modal vectors ``X`` (N,) or (N, k)."""
        return self.Phi_dd[lo:hi] @ X

    def deck_map(self) -> sp.csr_matrix:
        """Deck-space values from the state, (n_dd + 1, N): ``Phi_dd``."""
        return sp.csr_matrix(self.Phi_dd)

    def describe(self) -> dict:
        """The basis, for a run's summary (:meth:`ModalBasis.summary`)."""
        return self.basis.summary(self.reduction.static_correction)

    def within(self, d: np.ndarray, bound: float) -> np.ndarray:
        """Whether every displacement of each modal state (rows of ``d``) is finite and below
        ``bound`` (m): first by ``|Phi eta| <= |eta| max|Phi|`` (cheap), exactly only for rows that
        bound cannot clear."""
        ok = (np.abs(d) @ self._shape_max) < bound
        for i in np.flatnonzero(~ok):
            ok[i] = bool(np.all(np.abs(self.basis.shapes @ d[i]) < bound))
        return ok

    def physical(self, d: np.ndarray) -> np.ndarray:
        """Bridge displacements of modal states, ``(..., N) -> (..., n)``."""
        return d @ self.basis.shapes.T

    def initial_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros(self.n)
        return z, z.copy(), z.copy()


def residual_responses(bridge: LinearBridge, basis: ModalBasis, R: sp.spmatrix, deck_dofs: np.ndarray) -> np.ndarray:
    """``R (K^-1 - Phi Omega^-2 Phi^T)`` on the deck DOFs, padded: (n_resp, n_dd + 1).

    The static response of the truncated modes to a unit load on each deck DOF.
    """
    Rd = R.toarray() if sp.issparse(R) else np.asarray(R)
    KinvRt = spla.splu(sp.csc_matrix(bridge.K)).solve(np.asfortranarray(Rd.T))  # (n, n_resp), K symmetric
    RPhi = Rd @ basis.shapes
    w2 = basis.omega ** 2
    G = KinvRt[deck_dofs].T - (RPhi / w2) @ basis.shapes[deck_dofs].T
    return np.hstack([G, np.zeros((G.shape[0], 1))])


def make_operator(bridge: LinearBridge, h: float, integrator="newmark", reduction: Reduction = Reduction()):
    """The bridge operator of a reduction: :class:`BridgeOperator` or :class:`ModalOperator`."""
    if reduction.modal:
        return ModalOperator(bridge, h, integrator, ModalBasis.of(bridge, reduction), reduction)
    return BridgeOperator(bridge, h, integrator)
