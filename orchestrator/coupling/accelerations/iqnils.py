"""Interface quasi-Newton acceleration with an inverse Jacobian from least squares (IQN-ILS).

References
----------
.. [3] J. Degroote, K.-J. Bathe, J. Vierendeels, "Performance of a new
   partitioned procedure versus a monolithic procedure in fluid-structure
   interaction", Comput. Struct. 87 (2009) 793-801.
.. [4] B. Uekermann et al., "Quasi-Newton methods for partitioned simulations"
   and the preCICE documentation (QR2 filter, reuse of past time windows).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.linalg import solve_triangular

from ..validation import _require_int, _require_real
from .base import Acceleration

__all__ = ["IQNILS"]


class IQNILS(Acceleration):
    """Interface quasi-Newton with inverse Jacobian from least squares [3]_.

    From the secant pairs ``V = [dr ...]`` (scaled residual differences) and
    ``W = [dv~ ...]`` of successive iterations, newest first::

        c = argmin ||V c + r_k||,      v_{k+1} = v~_k + W c.

    The least-squares problem is solved through a QR decomposition of ``V``
    that also filters: a column whose part orthogonal to the newer kept
    columns (``|R_jj|``) is at most ``filter_tolerance`` times its own norm is
    dropped for good (the criterion of preCICE's QR2 filter). Columns of up
    to ``reuse`` past converged steps are kept besides the current step's.

    At most ``max_columns`` columns are used, and never more than the
    interface size ``n``; the oldest go first. ``n`` independent columns
    determine a linear model exactly, so a linear ``n``-dimensional problem
    converges in ``n + 2`` iterations (up to ``n + 3`` measured with the default
    filter), and any further column would be dependent and filtered anyway.
    A cap of ``n - 1`` loses that finite termination (measured: up to 24
    iterations for ``n = 3``); pass ``max_columns`` for a lower cap.

    Parameters
    ----------
    initial_omega : float
        Constant relaxation used when no secant information applies, > 0.
    reuse : int
        Number of past converged steps whose columns are kept, >= 0.
    max_columns : int, optional
        Cap of the number of columns (further bounded by ``n``).
    filter_tolerance : float
        Relative threshold of the QR filter, in [0, 1).
    force_initial_relaxation : bool
        True: the first iteration of every step uses constant relaxation
        with ``initial_omega`` (reused columns enter from the second
        iteration on). False: with reused columns, the first iteration is
        already a quasi-Newton step (preCICE's default; fewer iterations on
        slowly varying problems, less robust after abrupt changes).
    scale : optional
        See :class:`Acceleration`.
    """

    name = "iqn-ils"
    remembers_steps = True

    def __init__(
        self,
        *,
        initial_omega: float = 0.1,
        reuse: int = 0,
        max_columns: int | None = None,
        filter_tolerance: float = 1e-4,
        force_initial_relaxation: bool = True,
        scale=None,
    ) -> None:
        super().__init__(scale=scale)
        owner = "iqn-ils acceleration"
        self.initial_omega = _require_real(owner, "initial_omega", initial_omega, minimum=0.0)
        self.reuse = _require_int(owner, "reuse", reuse, minimum=0)
        self.max_columns = (None if max_columns is None
                            else _require_int(owner, "max_columns", max_columns, minimum=1))
        self.filter_tolerance = _require_real(owner, "filter_tolerance", filter_tolerance,
                                              minimum=0.0, strict=False)
        if self.filter_tolerance >= 1.0:
            raise ValueError(
                f"{owner} option 'filter_tolerance' must be in [0, 1); got {filter_tolerance!r}"
            )
        if not isinstance(force_initial_relaxation, (bool, np.bool_)):
            raise ValueError(
                f"{owner} option 'force_initial_relaxation' must be True or False; "
                f"got {force_initial_relaxation!r}"
            )
        self.force_initial_relaxation = bool(force_initial_relaxation)
        # Columns of the current step (newest first) and of past steps (newest step first).
        self._V: list[np.ndarray] = []
        self._W: list[np.ndarray] = []
        self._past: deque[tuple[list[np.ndarray], list[np.ndarray]]] = deque(maxlen=self.reuse or 1)
        self._previous_residual: np.ndarray | None = None
        self._previous_tilde: np.ndarray | None = None
        self._have_previous = False
        self._bound = 0
        #: Number of columns used by the last quasi-Newton update (diagnostics).
        self.columns_used = 0

    def _allocate(self, n: int) -> None:
        super()._allocate(n)
        self._bound = n
        if self.max_columns is not None:
            self._bound = min(self._bound, self.max_columns)
        self._previous_residual = np.empty(n)
        self._previous_tilde = np.empty(n)

    def start_step(self) -> None:
        self._V = []
        self._W = []
        self._have_previous = False

    def end_step(self, converged: bool) -> None:
        if converged and self.reuse > 0 and self._V:
            self._past.appendleft((self._V, self._W))
        self._V = []
        self._W = []
        self._have_previous = False

    def reset(self) -> None:
        super().reset()
        self._past.clear()
        self.start_step()

    @property
    def n_columns(self) -> int:
        """Number of stored columns (current step plus reused steps)."""
        return len(self._V) + sum(len(v) for v, _ in self._past)

    def _update(self, values, values_tilde, residual, scaled_residual) -> None:
        first_iteration = not self._have_previous
        if not first_iteration:
            self._V.insert(0, scaled_residual - self._previous_residual)
            self._W.insert(0, values_tilde - self._previous_tilde)
        np.copyto(self._previous_residual, scaled_residual)
        np.copyto(self._previous_tilde, values_tilde)
        self._have_previous = True

        if first_iteration and (self.force_initial_relaxation or not self._past):
            self.columns_used = 0
            values += self.initial_omega * residual
            return
        Q, R, W = self._filtered_qr()
        self.columns_used = R.shape[0]
        if self.columns_used == 0:
            values += self.initial_omega * residual
            return
        c = solve_triangular(R, -(Q.T @ scaled_residual), check_finite=False)
        np.add(values_tilde, W @ c, out=values)

    def _filtered_qr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """QR of the kept columns of V (newest first); prunes dropped columns.

        A Householder QR (LAPACK) of the newest ``bound`` columns; the first
        column ``j`` with ``|R_jj| <= filter_tolerance * ||v_j||`` (its part
        orthogonal to the newer columns) is removed for good and the QR
        repeated. Dropping is rare, so this is usually one factorisation.
        Columns beyond the bound (the oldest) are removed for good too.

        Returns ``Q`` (n x p), ``R`` (p x p, upper triangular) and the matching
        ``W`` (n x p).
        """
        # Flat candidate list, newest first, tagged with the group it came from.
        groups = [(self._V, self._W)] + list(self._past)
        tags = [g for g, (v_cols, _) in enumerate(groups) for _ in v_cols]
        v_all = [v for v_cols, _ in groups for v in v_cols]
        w_all = [w for _, w_cols in groups for w in w_cols]
        total = len(v_all)
        Q, R = self._factor_kept(v_all, w_all, tags)
        if len(v_all) != total:  # columns were dropped (rare): keep only the survivors
            self._regroup(len(groups), tags, v_all, w_all)
        W = np.column_stack(w_all) if w_all else np.empty((self._size, 0))
        return Q, R, W

    def _factor_kept(self, v_all: list[np.ndarray], w_all: list[np.ndarray],
                     tags: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Filtered QR of the candidate columns ``v_all`` (newest first).

        Removes, in place from the three parallel lists, every column the
        filter drops and every column beyond the bound. Returns ``Q`` (n x p)
        and ``R`` (p x p) of the ``p`` columns left.
        """
        tol = self.filter_tolerance
        n = self._size
        while True:
            m = min(len(v_all), self._bound)
            if m == 0:
                Q, R = np.empty((n, 0)), np.empty((0, 0))
                break
            V = np.column_stack(v_all[:m])
            Q, R = np.linalg.qr(V, mode="reduced")
            norms = np.linalg.norm(V, axis=0)
            bad = np.flatnonzero(np.abs(np.diagonal(R)) <= tol * norms)
            if bad.size == 0:
                break
            j = int(bad[0])
            del v_all[j], w_all[j], tags[j]
        del v_all[m:], w_all[m:], tags[m:]
        return Q, R

    def _regroup(self, n_groups: int, tags: list[int], v_all: list[np.ndarray],
                 w_all: list[np.ndarray]) -> None:
        """Store the kept columns back in their groups (current step, then past steps)."""
        new_groups: list[tuple[list[np.ndarray], list[np.ndarray]]] = [
            ([], []) for _ in range(n_groups)
        ]
        for tag, v, w in zip(tags, v_all, w_all):
            new_groups[tag][0].append(v)
            new_groups[tag][1].append(w)
        self._V, self._W = new_groups[0]
        self._past = deque(((v, w) for v, w in new_groups[1:] if v), maxlen=self._past.maxlen)
