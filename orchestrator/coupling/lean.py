"""The lean coupling loop: Gauss-Seidel (or one explicit pass) with one compiled call per iteration.

:class:`~.engine.CouplingEngine` is the general engine and the reference: any scheme,
acceleration and convergence measure, with Python objects per iteration. For the cases the FMI
master runs most, Gauss-Seidel with Newton's acceleration on the subsystems' Jacobians (or no
acceleration) and the explicit scheme, with the tolerance options, :class:`LeanCoupling` does
the same iteration over preallocated arrays: per iteration the two subsystem calls and one
compiled call (:func:`~.lean_kernels.iteration`), per step one more for the history and the
prediction. It needs numba (:func:`supports` says whether a configuration can run here); the
tests hold it to the engine.
"""
from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from trainbridge.models import jit as _jit

from . import lean_kernels as lk
from .config import CouplingConfig
from .errors import CouplingDivergedError
from .schemes import Subsystem

__all__ = ["LeanCoupling", "supports"]

logger = logging.getLogger(__package__)  # the engine's logger: one coupling logger

#: The floor of the reference norm of the relative test (:class:`~.convergence.RelativeConvergence`).
REFERENCE_FLOOR = 1e-12


def supports(config: CouplingConfig, has_jacobian: bool) -> bool:
    """Whether :class:`LeanCoupling` runs ``config`` here (numba present, a supported scheme,
    acceleration and convergence test; Newton only with the Jacobians)."""
    if not _jit.available() or config.convergence is not None:
        return False
    if config.y_relative_tolerance is not None or config.y_absolute_tolerance is not None:
        return False
    if config.acceleration_options:
        return False
    scheme, acc = config.scheme_name, config.acceleration_name
    if scheme == "explicit":
        return True
    return scheme == "gauss-seidel" and (acc == "none" or (acc == "newton" and has_jacobian))


class LeanCoupling:
    """Gauss-Seidel coupling of forces ``x`` (K,) over preallocated arrays.

    Parameters
    ----------
    config : CouplingConfig
        A configuration :func:`supports` accepts.
    K : int
        Length of ``x``.
    predictor_order : int
        Order of the extrapolation of the forces from past steps (0, 1 or 2).
    jacobian : callable, optional
        Newton's acceleration: ``jacobian(Jb)`` fills ``Jb`` (2 K K,) with ``d[z; zd]/dF`` (rows
        of K) of the current iteration; called at most once per update.
    vehicle_jacobian : callable, optional
        Newton's acceleration: ``vehicle_jacobian() -> Jv`` (K, 2K), ``dF/d[z; zd]`` of the
        vehicles (constant while the step size is: asked once, at the first update).
    piecewise : bool
        Whether the map may change between iterations (unilateral contact): ``J`` is then asked
        again before every update.

    Notes
    -----
    The FMI master's compiled steps (``orchestrator/master_kernels.py``) run this iteration
    themselves over the same arrays (``x``, ``Ft``, ``r``, ``Jv``, ``Jb``, ``Jb_flat``, ``M``,
    ``piv``, ``d``, ``hist``, ``state``, ``opts``, ``out``) and hand back ``n_hist`` and
    ``have_vehicle_jacobian``, so either may step a run from where the other left it.
    """

    def __init__(self, config: CouplingConfig, K: int, predictor_order: int,
                 jacobian: Callable[[np.ndarray], object] | None = None,
                 vehicle_jacobian: Callable[[], np.ndarray] | None = None, piecewise: bool = False):
        newton = config.acceleration_name == "newton" and config.iterates
        if newton and (jacobian is None or vehicle_jacobian is None):
            raise ValueError("LeanCoupling with acceleration 'newton' needs jacobian and vehicle_jacobian")
        if predictor_order not in (0, 1, 2):
            raise ValueError(f"predictor_order must be 0, 1 or 2; got {predictor_order!r}")
        self.config, self.K, self.order = config, K, int(predictor_order)
        self.iterates = config.iterates
        self._jacobian, self._vehicle_jacobian = jacobian, vehicle_jacobian
        self.Jv = np.zeros((K, 2 * K))
        self.have_vehicle_jacobian = False  # read at the first update
        self.Jb = np.zeros((2 * K, K))
        self.Jb_flat = self.Jb.reshape(-1)  # one view: the slave's pointer cache keeps it
        self.M, self.piv, self.d = np.zeros((K, K)), np.zeros(K, dtype=np.int64), np.zeros(K)
        self.x, self.r, self.Ft = np.zeros(K), np.zeros(K), np.zeros(K)
        self.hist = np.zeros((3, K))
        self.n_hist = 0
        self.state = np.zeros(1, dtype=np.int64)
        self.out = np.zeros(2)
        max_it = config.max_iterations if self.iterates else 1
        self.opts = lk.options(config.relative_tolerance, config.absolute_tolerance, REFERENCE_FLOOR,
                               config.min_iterations, max_it, config.norm == "max", piecewise, newton)
        self._iteration = _jit.Bound(lk.iteration)
        self._predict = _jit.Bound(lk.accept_and_predict)

    def start(self, F0: np.ndarray) -> None:
        """The forces at the start (N): the first history entry and the first prediction."""
        self.n_hist = self._predict(0, self.hist, 0, self.order, np.ascontiguousarray(F0, dtype=float), self.x,
                                    self.state)

    def step(self, first: Subsystem, second: Subsystem, step_index: int, time: float) -> tuple[np.ndarray, int, bool]:
        """Couple one communication step from the current prediction.

        ``first(x) -> y`` and ``second(y) -> x~`` as for :meth:`~.engine.CouplingEngine.step`;
        ``second``'s answer is copied at once. Returns the accepted forces ``x~`` (a buffer
        overwritten by the next step), the iterations and whether the step converged; the next
        step's prediction is made.

        Raises
        ------
        CouplingDivergedError
            A non-finite residual, a singular ``I - J``, or the iteration limit under
            ``on_nonconvergence = "fail"``.
        """
        x, Ft, fn, out = self.x, self.Ft, self._iteration, self.out
        if not self.iterates:
            np.copyto(Ft, second(first(x)))
            self._accept()
            return Ft, 1, True
        it, code = 0, lk.UPDATED
        while code == lk.UPDATED:
            it += 1
            np.copyto(Ft, second(first(x)))
            code = fn(0, it, self.state, x, Ft, self.r, self.Jv, self.Jb, self.M, self.piv, self.d, self.opts, out)
            if code == lk.NEEDS_JACOBIAN:
                self._read_jacobians()
                self.state[0] = lk.FRESH_JACOBIAN
                code = fn(0, it, self.state, x, Ft, self.r, self.Jv, self.Jb, self.M, self.piv, self.d, self.opts,
                          out)
        if code == lk.NON_FINITE:
            raise CouplingDivergedError(step_index, time, float(out[0]), iterations=it,
                                        reason="produced a non-finite residual")
        if code == lk.SINGULAR:
            raise CouplingDivergedError(step_index, time, float(out[0]), iterations=it,
                                        reason="met a singular I - J in Newton's step")
        converged = code == lk.CONVERGED
        if not converged:
            self.not_converged(step_index, time, it, float(out[0]))
        self._accept()
        return Ft, it, converged

    def _read_jacobians(self) -> None:
        if not self.have_vehicle_jacobian:
            Jv = np.asarray(self._vehicle_jacobian(), dtype=float)
            if Jv.shape != self.Jv.shape:
                raise ValueError(f"the vehicles' Jacobian has shape {Jv.shape}; expected {self.Jv.shape}")
            np.copyto(self.Jv, Jv)
            self.have_vehicle_jacobian = True
        self._jacobian(self.Jb_flat)

    def _accept(self) -> None:
        self.n_hist = self._predict(0, self.hist, self.n_hist, self.order, self.Ft, self.x, self.state)

    def not_converged(self, step_index: int, time: float, iterations: int, residual: float) -> None:
        """At the iteration limit: raise under ``"fail"``, else log a warning (as the engine does)."""
        if self.config.on_nonconvergence == "fail":
            raise CouplingDivergedError(step_index, time, residual, iterations=iterations)
        logger.warning("coupling at step %d (time %.9g s) did not converge in %d iterations (residual %.6e); "
                       "accepting the last iterate", step_index, time, iterations, residual)
