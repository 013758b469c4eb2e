"""The coupling engine: iterates two subsystems to agreement, one communication step at a time.

It knows nothing about what the subsystems model; it sees two callables and the interface
vectors they exchange (see the package documentation).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .config import CouplingConfig
from .convergence import IterationData, norm2
from .errors import CouplingDivergedError
from .schemes import Subsystem

__all__ = ["CouplingEngine", "StepResult"]

# The package's name, so that log configuration and captured records see one coupling logger.
logger = logging.getLogger(__package__)


@dataclass(frozen=True)
class StepResult:
    """Outcome of one communication step.

    Attributes
    ----------
    x : numpy.ndarray
        Last answer of ``second`` (the forces consistent with its subsystems'
        current end-of-step state).
    y : numpy.ndarray
        Last answer of ``first``.
    iterations : int
        Coupling iterations performed (each calls ``first`` and ``second`` once).
    converged : bool
        Whether the convergence measure held (always True for ``"explicit"``).
    residual_norm : float
        2-norm of ``x~ - x`` at the last iteration.
    """

    x: np.ndarray
    y: np.ndarray
    iterations: int
    converged: bool
    residual_norm: float


class CouplingEngine:
    """Iterates two subsystems to agreement, one communication step at a time.

    Parameters
    ----------
    config : CouplingConfig, optional
        Options; defaults to ``CouplingConfig()``.

    Notes
    -----
    The engine keeps the acceleration's state across steps (reused columns, the
    IQN-IMVJ Jacobian);
    use one engine per coupled problem and call :meth:`reset` after rolling
    the problem back to an unrelated state.
    """

    def __init__(self, config: CouplingConfig | None = None) -> None:
        self.config = CouplingConfig() if config is None else config
        if not isinstance(self.config, CouplingConfig):
            raise ValueError(f"CouplingEngine expects a CouplingConfig; got {config!r}")
        self.scheme = self.config.build_scheme()
        self.acceleration = self.config.build_acceleration()
        self.convergence = self.config.build_convergence()
        self._max_iterations = self.config.max_iterations if self.scheme.implicit else 1

    def reset(self) -> None:
        """Forget the history kept across steps."""
        self.acceleration.reset()

    def step(
        self,
        first: Subsystem,
        second: Subsystem,
        x0: np.ndarray,
        *,
        step_index: int,
        time: float,
        y0: np.ndarray | None = None,
    ) -> StepResult:
        """Couple one communication step.

        Parameters
        ----------
        first : callable
            ``first(x) -> y``; restores its subsystems to the start-of-step
            checkpoint, applies ``x`` as end-of-step input, steps, returns ``y``.
        second : callable
            ``second(y) -> x``; the same for the other side.
        x0 : array_like
            Predicted end-of-step ``x`` (e.g. :func:`extrapolate`).
        step_index : int
            Communication step index (for messages).
        time : float
            Start time of the step, s (for messages).
        y0 : array_like, optional
            Predicted ``y``. Jacobi starts from it (else from ``first(x0)``);
            Gauss-Seidel uses it only as the previous ``y`` of the first
            iteration's kinematic convergence test.

        Returns
        -------
        StepResult

        Raises
        ------
        CouplingDivergedError
            On a non-finite residual or output, and at the iteration limit
            under ``on_nonconvergence="fail"``.
        ValueError
            If ``x0`` is not a finite 1-D array or a subsystem returns a
            wrongly shaped array.

        Notes
        -----
        The engine copies the subsystems' answers (they may reuse a buffer)
        and passes them arrays it owns and overwrites later: callables must
        not modify their argument or keep a reference to it. After return, no
        further call is made: the subsystems are left in the state of the last
        iteration, which is the accepted one.
        """
        x0 = _checked_prediction(x0)
        debug = logger.isEnabledFor(logging.DEBUG)
        values = self.scheme.initialize(first, x0, None if y0 is None else np.asarray(y0, float))
        self.acceleration.start_step()
        data, iterations, converged, residual_norm = self._iterate(
            first, second, values, step_index, time, debug)
        self.acceleration.end_step(converged)
        if not converged and self.scheme.implicit and self.acceleration.remembers_steps:
            # what the acceleration carried from earlier steps (a Jacobian, secant pairs) can stall
            # a step where the interface changes (a wheel entering the deck): once more from the
            # prediction, with the acceleration as it starts a run
            logger.info("coupling at step %d (time %.9g s): no convergence in %d iterations (residual %.6e); "
                        "retrying the step with the acceleration's history cleared", step_index, time,
                        iterations, residual_norm)
            self.acceleration.reset()
            values = self.scheme.initialize(first, x0, None if y0 is None else np.asarray(y0, float))
            self.acceleration.start_step()
            data, more, converged, residual_norm = self._iterate(first, second, values, step_index, time, debug)
            iterations += more
            self.acceleration.end_step(converged)
        if not converged:
            self._not_converged(step_index, time, residual_norm)
        return self._result(data, iterations, converged, residual_norm)

    def _iterate(self, first: Subsystem, second: Subsystem, values: np.ndarray,
                 step_index: int, time: float,
                 debug: bool) -> tuple[IterationData, int, bool, float]:
        """Run the iterations of one step on ``values`` (updated in place).

        Returns the last iteration's data, the number of iterations, whether
        the step converged and the 2-norm of the last ``x`` residual. Closes
        the acceleration's step itself only when it raises (non-finite residual).
        """
        acceleration = self.acceleration
        data = None
        residual_norm = math.nan
        for iteration in range(1, self._max_iterations + 1):
            data = self.scheme.evaluate(first, second, values, iteration)
            residual_norm = norm2(data.x_residual)
            if not (np.isfinite(data.residual).all() and np.isfinite(data.y).all()):
                acceleration.end_step(False)
                raise CouplingDivergedError(step_index, time, residual_norm,
                                            iterations=iteration,
                                            reason="produced a non-finite residual")
            if debug:
                logger.debug("step %d (t=%.9g s) iteration %d: |r_x|_2 = %.6e",
                             step_index, time, iteration, residual_norm)
            if not self.scheme.implicit or self.convergence(data):
                acceleration.record(data.values_tilde, data.residual)
                return data, iteration, True, residual_norm
            if iteration < self._max_iterations:
                acceleration.update(values, data.values_tilde, data.residual)
        return data, self._max_iterations, False, residual_norm

    def _not_converged(self, step_index: int, time: float, residual_norm: float) -> None:
        """At the iteration limit: raise under ``"fail"``, else log a warning."""
        if self.config.on_nonconvergence == "fail":
            raise CouplingDivergedError(step_index, time, residual_norm,
                                        iterations=self._max_iterations)
        logger.warning(
            "coupling at step %d (time %.9g s) did not converge in %d iterations "
            "(residual %.6e); accepting the last iterate",
            step_index, time, self._max_iterations, residual_norm,
        )

    @staticmethod
    def _result(data: IterationData, iterations: int, converged: bool,
                residual_norm: float) -> StepResult:
        return StepResult(x=data.x_tilde.copy(), y=data.y.copy(), iterations=iterations,
                          converged=converged, residual_norm=residual_norm)


def _checked_prediction(x0: np.ndarray) -> np.ndarray:
    """``x0`` as a float array, after checking it is a non-empty finite 1-D array."""
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim != 1 or x0.size == 0 or not np.all(np.isfinite(x0)):
        raise ValueError(
            f"x0 must be a non-empty finite 1-D array (the predicted forces); got shape "
            f"{x0.shape}{'' if np.all(np.isfinite(x0)) else ' with non-finite values'}"
        )
    return x0
