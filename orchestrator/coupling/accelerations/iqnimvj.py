"""Interface quasi-Newton acceleration with a multi-vector Jacobian kept across steps (IQN-IMVJ).

References
----------
.. [5] A. E. J. Bogaers, S. Kok, B. D. Reddy, T. Franz, "Quasi-Newton methods for implicit
   black-box FSI coupling", Comput. Methods Appl. Mech. Eng. 279 (2014) 113-132.
.. [6] F. Lindner, M. Mehl, K. Scheufele, B. Uekermann, "A comparison of various quasi-Newton
   schemes for partitioned fluid-structure interaction", Proc. COUPLED 2015 (restart modes).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.blas import dtrsm, dtrsv

from ..validation import _require_choice, _require_int, _require_real
from .base import Acceleration

__all__ = ["IQNIMVJ"]

_RESTARTS = ("none", "reset")


class IQNIMVJ(Acceleration):
    """Interface quasi-Newton with a multi-vector Jacobian kept across steps [5]_.

    The acceleration keeps a dense matrix ``J`` (n x n) that maps a change of
    the (scaled) residual to the change of the subsystems' answer ``v~``. In
    every iteration, from secant pairs ``V = [dr ...]`` and ``W = [dv~ ...]``,
    it solves ``c = argmin ||V c + r_k||`` and sets::

        v_{k+1} = v~_k + W c - J (r_k + V c),

    the least-squares step plus the Jacobian on the part of the residual that
    the columns do not explain. The columns are this step's pairs (newest
    first) and one pair for each of the ``reuse`` latest converged steps, from
    its first to its converged iteration. On a slowly varying problem the
    first residual of a step is close to a combination of the last steps'
    first residuals, and the same combination of their corrections is a time
    extrapolation of the correction: the first quasi-Newton step is then
    already accurate to the tolerance. After a converged step the Jacobian
    takes that step's pairs with the least change (multi-vector update)::

        J <- J + (W_s - J V_s) (V_s^T V_s)^+ V_s^T.

    The starting Jacobian ``(1 - initial_omega) I`` (times the scale) makes the
    very first iteration constant under-relaxation.

    The least squares use a Gram-Schmidt QR (reorthogonalised) of the columns,
    newest first; a column whose part orthogonal to the newer kept ones is at
    most ``filter_tolerance`` times its norm is left out (the criterion of the
    QR2 filter). At most ``min(n, max_columns)`` columns are used, the oldest
    go first. The work arrays are allocated once.

    Parameters
    ----------
    initial_omega : float
        Relaxation factor of the starting Jacobian, > 0 (the first step's
        first iteration is ``v_1 = v_0 + initial_omega r_0``).
    reuse : int
        Number of past converged steps that each keep one secant pair, >= 0.
    restart : {"none", "reset"}
        ``"none"``: the Jacobian is kept for the whole run. ``"reset"``: it
        returns to the starting one every ``restart_interval`` converged
        steps (forgets what may have gone stale on a strongly changing problem).
    restart_interval : int
        Converged steps between resets under ``restart="reset"``, >= 1.
    filter_tolerance : float
        Relative threshold of the QR filter, in [0, 1).
    max_columns : int, optional
        Cap of the number of secant columns (further bounded by ``n``).
    reset_on_failure : bool
        After a step that did not converge, return to the starting Jacobian
        and forget the past steps' pairs (else only that step is skipped).
    scale : optional
        See :class:`Acceleration`.
    """

    name = "iqn-imvj"
    remembers_steps = True

    def __init__(
        self,
        *,
        initial_omega: float = 0.5,
        reuse: int = 6,
        restart: str = "none",
        restart_interval: int = 100,
        filter_tolerance: float = 1e-6,
        max_columns: int | None = None,
        reset_on_failure: bool = True,
        scale=None,
    ) -> None:
        super().__init__(scale=scale)
        owner = "iqn-imvj acceleration"
        self.initial_omega = _require_real(owner, "initial_omega", initial_omega, minimum=0.0)
        self.reuse = _require_int(owner, "reuse", reuse, minimum=0)
        self.restart = _require_choice(owner, "restart", restart, _RESTARTS)
        self.restart_interval = _require_int(owner, "restart_interval", restart_interval, minimum=1)
        self.filter_tolerance = _require_real(owner, "filter_tolerance", filter_tolerance,
                                              minimum=0.0, strict=False)
        if self.filter_tolerance >= 1.0:
            raise ValueError(
                f"{owner} option 'filter_tolerance' must be in [0, 1); got {filter_tolerance!r}"
            )
        self.max_columns = (None if max_columns is None
                            else _require_int(owner, "max_columns", max_columns, minimum=1))
        if not isinstance(reset_on_failure, (bool, np.bool_)):
            raise ValueError(
                f"{owner} option 'reset_on_failure' must be True or False; "
                f"got {reset_on_failure!r}"
            )
        self.reset_on_failure = bool(reset_on_failure)
        self._jacobian: np.ndarray | None = None
        self._m = 0              # this step's columns, newest first in _V, _W
        self._n_past = 0         # past steps' pairs, newest first in _Vp, _Wp
        self._have_previous = False
        self._steps_since_restart = 0
        #: Number of secant columns used by the last update (diagnostics).
        self.columns_used = 0

    # -- storage -------------------------------------------------------------------

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        cap = n if self.max_columns is None else min(n, self.max_columns)
        self._cap = cap
        self._V, self._W = np.empty((n, cap), order="F"), np.empty((n, cap), order="F")
        self._Vp = np.empty((n, max(self.reuse, 1)), order="F")
        self._Wp = np.empty((n, max(self.reuse, 1)), order="F")
        # Candidate columns of one factorisation and their QR.
        self._Vc, self._Wc = np.empty((n, cap), order="F"), np.empty((n, cap), order="F")
        self._Q, self._R = np.empty((n, cap), order="F"), np.zeros((cap, cap), order="F")
        self._coef, self._h = np.empty(cap), np.empty(cap)
        self._perp, self._work = np.empty(n), np.empty(n)
        self._previous_residual, self._previous_tilde = np.empty(n), np.empty(n)
        self._first_residual, self._first_tilde = np.empty(n), np.empty(n)
        self._jacobian = np.empty((n, n))
        self._initial_jacobian()

    def _initial_jacobian(self) -> None:
        """``J = (1 - initial_omega) diag(scale)`` (the identity without a scale)."""
        J = self._jacobian
        J.fill(0.0)
        n = J.shape[0]
        diag = np.ones(n) if self._inv_scale is None else 1.0 / np.broadcast_to(self._inv_scale, (n,))
        np.fill_diagonal(J, (1.0 - self.initial_omega) * diag)

    @property
    def jacobian(self) -> np.ndarray | None:
        """A copy of the current Jacobian estimate (None before the first update)."""
        return None if self._jacobian is None else self._jacobian.copy()

    @property
    def n_columns(self) -> int:
        """Number of stored columns (this step's plus one per reused past step)."""
        return self._m + self._n_past

    # -- lifecycle -----------------------------------------------------------------

    def start_step(self) -> None:
        self._m = 0
        self._have_previous = False

    def end_step(self, converged: bool) -> None:
        if self._jacobian is not None and self._have_previous:
            if converged:
                self._absorb_step()
                self._keep_step()
                self._steps_since_restart += 1
                if self.restart == "reset" and self._steps_since_restart >= self.restart_interval:
                    self._initial_jacobian()
                    self._steps_since_restart = 0
            elif self.reset_on_failure:
                self._initial_jacobian()
                self._n_past = 0
                self._steps_since_restart = 0
        self.start_step()

    def reset(self) -> None:
        super().reset()
        self._jacobian = None
        self._n_past = 0
        self._steps_since_restart = 0
        self.start_step()

    def _absorb_step(self) -> None:
        """``J <- J + (W - J V) R^-1 Q^T`` with this step's columns (filtered)."""
        m = self._m
        if m == 0:
            return
        self._Vc[:, :m] = self._V[:, :m]
        self._Wc[:, :m] = self._W[:, :m]
        p = self._factor(m)
        if p == 0:
            return
        D = self._Wc[:, :p] - self._jacobian @ self._Vc[:, :p]
        Z = dtrsm(1.0, self._R[:p, :p], self._Q[:, :p].T.copy(order="F"))
        self._jacobian += D @ Z

    def _keep_step(self) -> None:
        """Keep the step's pair from its first to its converged iteration (newest first)."""
        if self.reuse == 0 or self._m == 0:
            return
        k = min(self._n_past, self.reuse - 1)
        self._Vp[:, 1:k + 1] = self._Vp[:, :k]
        self._Wp[:, 1:k + 1] = self._Wp[:, :k]
        np.subtract(self._previous_residual, self._first_residual, out=self._Vp[:, 0])
        np.subtract(self._previous_tilde, self._first_tilde, out=self._Wp[:, 0])
        self._n_past = k + 1

    # -- iteration -----------------------------------------------------------------

    def _update(self, values, values_tilde, residual, scaled_residual) -> None:
        self._record(values_tilde, scaled_residual)
        p = self._factor(self._candidates())
        self.columns_used = p
        perp = self._perp
        np.copyto(perp, scaled_residual)
        np.copyto(values, values_tilde)
        if p:
            c = self._coef[:p]
            np.dot(self._Q[:, :p].T, scaled_residual, out=c)
            perp -= self._Q[:, :p] @ c          # the part no column explains
            c = dtrsv(self._R[:p, :p], c)
            values -= self._Wc[:, :p] @ c
        values -= np.dot(self._jacobian, perp, out=self._work)

    def _record(self, values_tilde, scaled_residual) -> None:
        """Add the secant pair to the previous iteration of this step (from the second on)."""
        if self._have_previous:
            m = min(self._m, self._cap - 1)
            self._V[:, 1:m + 1] = self._V[:, :m]
            self._W[:, 1:m + 1] = self._W[:, :m]
            np.subtract(scaled_residual, self._previous_residual, out=self._V[:, 0])
            np.subtract(values_tilde, self._previous_tilde, out=self._W[:, 0])
            self._m = m + 1
        else:
            np.copyto(self._first_residual, scaled_residual)
            np.copyto(self._first_tilde, values_tilde)
        np.copyto(self._previous_residual, scaled_residual)
        np.copyto(self._previous_tilde, values_tilde)
        self._have_previous = True

    def _candidates(self) -> int:
        """Copy this step's and the past steps' columns (newest first, capped) into ``_Vc``."""
        m = self._m
        k = min(self._n_past, self._cap - m)
        self._Vc[:, :m], self._Wc[:, :m] = self._V[:, :m], self._W[:, :m]
        self._Vc[:, m:m + k], self._Wc[:, m:m + k] = self._Vp[:, :k], self._Wp[:, :k]
        return m + k

    def _factor(self, m: int) -> int:
        """Filtered QR of the candidate columns ``_Vc[:, :m]`` (newest first), in place.

        Classical Gram-Schmidt with one reorthogonalisation, column by column:
        a column whose part orthogonal to the newer kept ones has a norm of at
        most ``filter_tolerance`` times its own is left out (it and its ``W``
        column are overwritten by the next candidates). Returns the number
        ``p`` of columns kept: ``_Vc[:, :p] = _Q[:, :p] _R[:p, :p]``.
        """
        Vc, Wc, Q, R, h = self._Vc, self._Wc, self._Q, self._R, self._h
        tol = self.filter_tolerance
        p = 0
        for j in range(m):
            q = Q[:, p]
            np.copyto(q, Vc[:, j])
            norm = float(np.sqrt(q @ q))
            if p:
                Qp, hp = Q[:, :p], h[:p]
                np.dot(Qp.T, q, out=hp)
                R[:p, p] = hp
                q -= Qp @ hp
                np.dot(Qp.T, q, out=hp)
                R[:p, p] += hp
                q -= Qp @ hp
            rho = float(np.sqrt(q @ q))
            if rho == 0.0 or rho <= tol * norm:
                continue
            q /= rho
            R[p, p] = rho
            if p != j:
                Vc[:, p], Wc[:, p] = Vc[:, j], Wc[:, j]
            p += 1
        return p
