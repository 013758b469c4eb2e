"""The largest vertical deck acceleration of a passage, as EN 1990 Annex A2 checks it.

EN 1990 A2.4.4.2.1 limits the peak vertical deck acceleration to 3.5 m/s^2 on ballasted track
and 5 m/s^2 on directly fastened track, computed with the modes up to the Eurocode cutoff (the
greatest of 30 Hz, 1.5 f0 and f3; EN 1991-2 §6.4.6.5(4)). The acceleration of every deck node is
therefore taken from the modal accelerations of those modes, ``a_deck = Phi_v Phi_c^T M a`` for
the full model (``Phi_v`` the mode shapes at the deck nodes' vertical DOFs) and
``a_deck = Phi_v eta''`` for a modal bridge (its modes up to the cutoff).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import jit as _jit
from ..bridge.linear import LinearBridge
from ..bridge.modal_bridge import ModalBasis, Reduction
from ..jit import u as _u

log = logging.getLogger(__name__)

#: EN 1990 A2.4.4.2.1(4): peak vertical deck acceleration, m/s^2.
LIMITS_M_S2 = {"ballasted": 3.5, "direct_fastening": 5.0}


def deck_nodes(bridge: LinearBridge) -> tuple[np.ndarray, np.ndarray]:
    """``(x, dof)``: each deck node's position along the deck (m) and its vertical reduced DOF
    (``n`` if restrained), in order along x."""
    x = np.concatenate([bridge.deck_ends[:, 0], bridge.deck_ends[-1:, 1]])
    dof = np.concatenate([bridge.deck_index[:, 0], bridge.deck_index[-1:, 2]])
    return x, dof


@dataclass(frozen=True)
class DeckAcceleration:
    """The largest |vertical acceleration| of every deck node over a passage.

    Attributes
    ----------
    x : ndarray (n_nodes,)
        Deck node positions, m.
    peak : ndarray (n_nodes,)
        Largest absolute vertical acceleration at each node, m/s^2 (0 at supports).
    cutoff_hz : float
        Modes up to this frequency were kept, Hz.
    modes : int
        Their number.
    complete : bool
        False when a modal bridge keeps fewer modes than the cutoff asks for: the accelerations
        are then those of its own modes only.
    """

    x: np.ndarray
    peak: np.ndarray
    cutoff_hz: float
    modes: int
    complete: bool = True

    def as_dict(self) -> dict:
        """For ``summary.json``: the largest value and where, the limits and the values along the deck."""
        k = int(np.argmax(self.peak))
        top = float(self.peak[k])
        return {"max_m_s2": top, "x_m": float(self.x[k]), "cutoff_hz": self.cutoff_hz, "modes": self.modes,
                "limits_m_s2": dict(LIMITS_M_S2), **{f"{name}_ok": top <= lim for name, lim in LIMITS_M_S2.items()},
                "along_deck": {"x_m": self.x.tolist(), "max_m_s2": self.peak.tolist()},
                "complete": self.complete,
                "note": ("EN 1990 A2.4.4.2.1: modes up to the greatest of 30 Hz, 1.5 f0 and f3" if self.complete else
                         "the modal bridge's own modes only: it keeps fewer than EN 1990 A2.4.4.2.1 asks for "
                         "(up to the greatest of 30 Hz, 1.5 f0 and f3)")}


class DeckAccelerationMeter:
    """Running maxima of the deck accelerations of the states of a passage, block by block.

    Parameters
    ----------
    bridge : LinearBridge
    op : BridgeOperator or ModalOperator
        The operator whose states are fed to :meth:`add` (accelerations of DOFs or of modes).
    """

    def __init__(self, bridge: LinearBridge, op):
        self.x, dof = deck_nodes(bridge)
        free = dof < bridge.n
        code = ModalBasis.of(bridge, Reduction("modal"))  # the Eurocode cutoff
        self.cutoff_hz = code.cutoff_hz
        self.complete = True
        if op.modal:  # the bridge's own modes up to the cutoff: their accelerations are the state's
            keep = np.flatnonzero(op.basis.freq_hz <= code.cutoff_hz * (1 + 1e-9))  # f3 itself may be the cutoff
            shapes = op.basis.shapes[:, keep]
            self.to_modes = None
            self.complete = len(keep) >= len(code.freq_hz)
            if not self.complete:
                log.warning("deck acceleration from the modal bridge's %d modes only: EN 1990 A2.4.4.2.1 asks "
                            "for the %d modes up to %.1f Hz", len(keep), len(code.freq_hz), code.cutoff_hz)
        else:  # modal accelerations of the full model's state: eta'' = Phi_c^T M a
            keep = None
            shapes = code.shapes
            self.to_modes = np.ascontiguousarray(bridge.M @ shapes)  # (n, N), M symmetric
        self.keep, self.modes = keep, shapes.shape[1]
        B = np.zeros((shapes.shape[1], len(dof)))
        B[:, free] = shapes[dof[free]].T
        self.to_deck = B  # (N, n_nodes): mode shapes at the deck nodes (0 at supports)
        self.peak = np.zeros(len(dof))
        # the compiled step follows these modes itself (kernels._meter_step): their shapes on
        # deck space, effective stiffness and damping, for the operator's integrator and step
        freq = code.freq_hz if keep is None else op.basis.freq_hz[keep]
        damping = code.damping if keep is None else op.basis.damping[keep]
        w2 = (2.0 * np.pi * freq) ** 2
        PhiT = np.zeros((shapes.shape[1], len(op.deck_dofs) + 1))
        PhiT[:, :-1] = shapes[op.deck_dofs].T
        self.kernel_modes = (PhiT, w2 + op.ca + op.cv * damping, np.ascontiguousarray(damping))

    def add(self, a: np.ndarray) -> None:
        """Accelerations of a block of states (m, n_state): of the DOFs (m/s^2) or of the modes."""
        self.add_modal(a[:, self.keep] if self.to_modes is None else a @ self.to_modes)

    def add_modal(self, eta_dd: np.ndarray) -> None:
        """Accelerations of the followed modes over a block of steps (m, modes)."""
        np.maximum(self.peak, np.abs(eta_dd @ self.to_deck).max(axis=0), out=self.peak)

    def result(self) -> DeckAcceleration:
        return DeckAcceleration(x=self.x.copy(), peak=self.peak.copy(), cutoff_hz=float(self.cutoff_hz),
                                modes=int(self.modes), complete=self.complete)


class LoadMeter:
    """The deck acceleration of a passage from its wheel loads, fed row by row in blocks, as the
    coupled solver's meter has it.

    The modes up to the Eurocode cutoff follow their own Newmark (average acceleration) steps
    under the loads ``N_b^T F`` of each step, exact for the full model with classical damping:
    the steps the compiled meter makes, so a co-simulation's contact forces give the deck
    acceleration a coupled run with those forces gives.

    Parameters
    ----------
    bridge : LinearBridge
    h : float
        Step, s.
    """

    def __init__(self, bridge: LinearBridge, h: float):
        from ..integrators import make_integrator

        self.bridge, self.h = bridge, float(h)
        self.code = ModalBasis.of(bridge, Reduction("modal"))
        self.x, dof = deck_nodes(bridge)
        free = dof < bridge.n
        self.shapes = np.vstack([self.code.shapes, np.zeros((1, self.code.shapes.shape[1]))])  # padded: restrained
        self.scheme = make_integrator("newmark")
        self.ca, self.cv = self.scheme.coefficients(self.h)
        self.w2, self.c = self.code.omega ** 2, self.code.damping
        self.keff = self.w2 + self.ca + self.cv * self.c
        self.state = tuple(np.zeros(len(self.w2)) for _ in range(3))  # at rest; the meter steps them in place
        self.B = np.zeros((len(dof), len(self.w2)))  # the modes at each deck node's vertical DOF
        self.B[free] = self.code.shapes[dof[free]]
        self.peak = np.zeros(len(dof))
        self.rows = 0

    def add(self, x: np.ndarray, F: np.ndarray) -> None:
        """Consecutive rows (row 0 at t = 0, the bridge at rest): axle positions (m) and contact
        forces (N, compression positive; off the deck they load nothing), (m, na) each."""
        x, F = np.asarray(x, dtype=float), np.asarray(F, dtype=float)
        skip = 1 if self.rows == 0 else 0
        self.rows += len(x)
        x, F = x[skip:], F[skip:]
        if not len(x):
            return
        pts = self.bridge.deck_interpolation(x.ravel())
        q, qd, qdd = self.state
        modes = LoadModes(self.shapes, self.B, self.keff, self.c, q, qd, qdd)
        _meter_rows(np.ascontiguousarray(pts.N), np.ascontiguousarray(F), np.ascontiguousarray(pts.index),
                    modes, self.ca, self.cv, self.h, self.peak)

    def result(self) -> DeckAcceleration:
        return DeckAcceleration(x=self.x.copy(), peak=self.peak.copy(), cutoff_hz=float(self.code.cutoff_hz),
                                modes=len(self.w2))


class LoadModes(NamedTuple):
    """The modes a :class:`LoadMeter` follows, for :func:`_meter_rows`.

    Attributes
    ----------
    shapes : ndarray (n + 1, Nm)
        Their shapes by reduced DOF (a zero last row: restrained).
    deck : ndarray (n_nodes, Nm)
        Their values at each deck node's vertical DOF.
    keff, damping : ndarray (Nm,)
        ``w^2 + ca + cv c`` and ``c = 2 zeta w`` (1/s^2, 1/s).
    q, qd, qdd : ndarray (Nm,)
        Their state, stepped in place.
    """

    shapes: np.ndarray
    deck: np.ndarray
    keff: np.ndarray
    damping: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@_jit.jit
def _meter_rows(N, F, index, modes, ca, cv, h, peak):
    """The modes of a :class:`LoadMeter` stepped over rows of wheel loads, their peaks kept.

    ``N``, ``index`` (m na, 4): the deck interpolation of every row's axles (eq. 15; ``index`` the
    reduced DOF, ``n`` where restrained, the zero row of ``modes.shapes``); ``F`` (m, na) the
    contact forces, N; ``modes`` (:class:`LoadModes`, its state stepped in place); ``ca, cv``
    Newmark's coefficients and ``h`` the step, s; ``peak`` (n_nodes,) the largest |acceleration|
    so far, m/s^2, raised in place. Each mode takes the average-acceleration step of its own
    equation under ``-Phi^T N_b^T F`` (the history of :class:`~..integrators.Newmark`, beta 1/4,
    gamma 1/2).
    """
    Phi, deck, keff, damping = modes.shapes, modes.deck, modes.keff, modes.damping
    q, qd, qdd = modes.q, modes.qd, modes.qdd
    m, na = F.shape
    nm = q.shape[0]
    f = np.zeros(nm)
    for r in range(m):
        f[:] = 0.0
        for a in range(na):
            p = r * na + a
            for k in range(4):
                w = N[p, k] * F[r, a]
                row = Phi[index[p, k]]
                for i in range(nm):
                    f[_u(i)] += w * row[_u(i)]
        for i in range(nm):
            ha = -ca * (q[i] + h * qd[i]) - qdd[i]
            hv = qd[i] + 0.5 * h * qdd[i] + 0.5 * h * ha
            qi = -(ha + damping[i] * hv + f[i]) / keff[i]
            q[i], qd[i], qdd[i] = qi, cv * qi + hv, ca * qi + ha
        for d in range(deck.shape[0]):
            at = deck[d]
            acc = 0.0
            for i in range(nm):
                acc += qdd[_u(i)] * at[_u(i)]
            peak[d] = max(peak[d], abs(acc))


def deck_acceleration_of_loads(bridge: LinearBridge, h: float, x: np.ndarray, F: np.ndarray) -> DeckAcceleration:
    """:class:`LoadMeter` of a whole passage: ``x``, ``F`` (n_steps + 1, na), m and N, row 0 at t = 0."""
    meter = LoadMeter(bridge, h)
    meter.add(x, F)
    return meter.result()
