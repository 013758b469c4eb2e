"""The full FE bridge prefactored for time stepping: :class:`BridgeOperator`.

The effective matrix ``Keff = K + ca M + cv C`` of the integrator's step is factorised once and its
inverse restricted to the deck's DOFs precomputed, so that a wheel load costs a gather and a small
product. :class:`~trainbridge.models.bridge.modal_bridge.ModalOperator` is the same interface over
modal coordinates. The coupled solver and the partitioned bridge step both use it.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..integrators import make_integrator
from .banded import factor_spd
from .deck_table import deck_space
from .linear import LinearBridge


class BridgeOperator:
    """Prefactored effective bridge matrix and its inverse restricted to the deck's DOFs.

    The full FE model; :class:`~trainbridge.models.bridge.modal_bridge.ModalOperator` is the same
    interface over modal coordinates.

    ``Zfull = Keff^-1[:, deck]`` and ``Zdd = Keff^-1[deck, deck]`` are computed once so that a wheel
    load costs a gather and a small product, not a solve (DESIGN section 9). Deck-space arrays are
    padded with one zero entry (index ``n_dd``) standing for restrained DOFs.
    """

    modal = False

    def __init__(self, bridge: LinearBridge, h: float, integrator="newmark"):
        self.bridge = bridge
        self.h = float(h)
        self.scheme = make_integrator(integrator)
        self.ca, self.cv = self.scheme.coefficients(self.h)
        Keff = bridge.K + self.ca * bridge.M + self.cv * bridge.C
        self.lu = factor_spd(Keff)  # band Cholesky after reordering (SuperLU if not SPD)
        n = bridge.n
        dd, self.dmap = deck_space(bridge)
        self.n_dd = len(dd)
        self.deck_dofs = dd
        E = np.zeros((n, self.n_dd), order="F")
        E[dd, np.arange(self.n_dd)] = 1.0
        Z = self.lu.solve(E)
        self.Zfull = np.hstack([Z, np.zeros((n, 1))])  # (n, n_dd + 1)
        self.Zdd = np.vstack([self.Zfull[dd], np.zeros((1, self.n_dd + 1))])  # (n_dd + 1, n_dd + 1)
        self.M, self.C = bridge.M.tocsr(), bridge.C.tocsr()
        self._MC = sp.hstack([bridge.M, bridge.C]).tocsr()  # M ha + C hv as one product

    def history(self, state):
        """``(hv, ha, d_star)``: histories and the displacement under no contact force."""
        d, v, a = state
        hv, ha = self.scheme.history(d, v, a, self.h)
        rhs = self._MC @ np.concatenate((ha, hv))
        np.negative(rhs, out=rhs)
        d_star = self.lu.solve(rhs)
        return hv, ha, d_star

    @property
    def history_matrix(self) -> sp.csr_matrix:
        """``[M C]`` (n, 2n): the history load ``M ha + C hv`` as one product with ``[ha; hv]``."""
        return self._MC

    @property
    def n(self) -> int:
        return self.bridge.n

    def deck_values(self, X: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """Deck-space values ``[lo, hi)`` of state vectors ``X`` (n,) or (n, k): a gather."""
        return X[self.deck_dofs[lo:hi]]

    def deck_map(self) -> sp.csr_matrix:
        """Deck-space values from the state, (n_dd + 1, n): one unit entry a deck DOF."""
        return sp.csr_matrix((np.ones(self.n_dd), (np.arange(self.n_dd), self.deck_dofs)), shape=(self.n_dd + 1, self.n))

    @staticmethod
    def describe() -> None:
        """The full model needs no description."""
        return None

    @staticmethod
    def within(d: np.ndarray, bound: float) -> np.ndarray:
        """Whether every displacement of each state (rows of ``d``) is finite and below ``bound`` (m)."""
        return np.all(np.abs(d) < bound, axis=1)

    @staticmethod
    def physical(d: np.ndarray) -> np.ndarray:
        """Bridge displacements of states (the state is the displacement)."""
        return d

    def initial_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = np.zeros(self.bridge.n)
        return z, z.copy(), z.copy()
