"""Errors raised by the coupling engine: failed computations, hence :class:`RunFailed`."""

from __future__ import annotations

from ..errors import RunFailed

__all__ = ["CouplingDivergedError", "CouplingError"]


class CouplingError(RunFailed):
    """Base class of the errors raised by the coupling engine (a failed computation)."""


class CouplingDivergedError(CouplingError):
    """The coupling iteration of one communication step failed.

    Raised when the iteration limit is hit under the ``"fail"`` policy, and
    always when a residual (or an output) is not finite.

    Parameters
    ----------
    step : int
        Communication step index.
    time : float
        Start time of the step, s.
    residual : float
        2-norm of the residual of ``x`` at the last iteration.
    iterations : int, optional
        Number of coupling iterations performed.
    reason : str, optional
        What went wrong, e.g. ``"did not converge"``.
    """

    def __init__(
        self,
        step: int,
        time: float,
        residual: float,
        *,
        iterations: int | None = None,
        reason: str = "did not converge",
    ) -> None:
        self.step = step
        self.time = time
        self.residual = residual
        self.iterations = iterations
        self.reason = reason
        after = "" if iterations is None else f" after {iterations} iteration(s)"
        super().__init__(
            f"coupling at step {step} (time {time:.9g} s) {reason}{after}: "
            f"residual {residual:.6e}"
        )
