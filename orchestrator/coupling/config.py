"""Options of the coupling iteration (:class:`CouplingConfig`), validated on construction."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .accelerations import ACCELERATIONS, Acceleration
from .convergence import (
    NORMS,
    AbsoluteConvergence,
    AllOf,
    ConvergenceMeasure,
    MinIterations,
    RelativeConvergence,
)
from .schemes import SCHEMES, CouplingScheme
from .validation import _registry_name, _require_choice, _require_int, _require_real, _resolve

__all__ = ["CouplingConfig"]


_ON_NONCONVERGENCE = ("fail", "accept")


@dataclass(frozen=True)
class CouplingConfig:
    """Options of the coupling iteration.

    Parameters
    ----------
    scheme : str or type
        Key of :data:`SCHEMES` or a :class:`CouplingScheme` subclass.
    acceleration : str or type
        Key of :data:`ACCELERATIONS` or an :class:`Acceleration` subclass.
    acceleration_options : mapping
        Keyword arguments of the acceleration's constructor (e.g. ``omega``,
        ``initial_omega``, ``max_omega``, ``reuse``, ``max_columns``,
        ``filter_tolerance``, ``force_initial_relaxation``, ``restart``,
        ``restart_interval``, ``reset_on_failure``, ``scale``).
    relative_tolerance : float or None
        ``||x~ - x|| <= tol * ||x~||`` (dimensionless).
    absolute_tolerance : float or None
        ``||x~ - x|| <= tol`` (units of x, e.g. N).
    y_relative_tolerance, y_absolute_tolerance : float or None
        The same on the change of the kinematics ``y`` between iterations
        (units of y, e.g. m, for the absolute one).
    min_iterations : int
        Minimum number of coupling iterations per step, >= 1.
    max_iterations : int
        Iteration limit per step, >= ``min_iterations``.
    norm : {"2", "max"}
        Norm of the tolerance tests: Euclidean over all components (not
        divided by sqrt(n)) or max-norm.
    on_nonconvergence : {"fail", "accept"}
        At the iteration limit: raise :class:`CouplingDivergedError`, or
        return ``converged=False`` with a logged warning.
    convergence : ConvergenceMeasure, optional
        A custom measure used instead of the tolerance options above.

    Notes
    -----
    All given tolerances must hold together (plus ``min_iterations``). At
    least one tolerance (or ``convergence``) is required for implicit schemes.
    For Jacobi, where ``x~ = x_k`` can hold while ``y`` is still wrong, the
    ``y`` tests default to the ``x`` tolerances when neither ``y`` tolerance
    is given.
    """

    scheme: str | type[CouplingScheme] = "gauss-seidel"
    acceleration: str | type[Acceleration] = "iqn-imvj"
    acceleration_options: Mapping[str, Any] = field(default_factory=dict)
    relative_tolerance: float | None = 1e-8
    absolute_tolerance: float | None = None
    y_relative_tolerance: float | None = None
    y_absolute_tolerance: float | None = None
    min_iterations: int = 1
    max_iterations: int = 50
    norm: str = "2"
    on_nonconvergence: str = "fail"
    convergence: ConvergenceMeasure | None = None

    def __post_init__(self) -> None:
        owner = "coupling"
        scheme_cls = _resolve(SCHEMES, self.scheme, CouplingScheme, "scheme")
        acc_cls = _resolve(ACCELERATIONS, self.acceleration, Acceleration, "acceleration")
        if acc_cls.name == "newton" and scheme_cls.implicit and not _is_gauss_seidel(scheme_cls):
            raise ValueError(f"coupling option 'acceleration' = 'newton' needs scheme 'gauss-seidel' (the Jacobian is "
                             f"that of the forces' fixed-point map); got scheme {self.scheme!r}")
        if not isinstance(self.acceleration_options, Mapping):
            raise ValueError(
                f"coupling option 'acceleration_options' must be a mapping of keyword "
                f"arguments; got {self.acceleration_options!r}"
            )
        for key in ("relative_tolerance", "absolute_tolerance",
                    "y_relative_tolerance", "y_absolute_tolerance"):
            value = getattr(self, key)
            if value is not None:
                _require_real(owner, key, value, minimum=0.0)
        _require_int(owner, "min_iterations", self.min_iterations, minimum=1)
        _require_int(owner, "max_iterations", self.max_iterations, minimum=1)
        if self.max_iterations < self.min_iterations:
            raise ValueError(
                f"coupling option 'max_iterations' = {self.max_iterations!r} is below "
                f"'min_iterations' = {self.min_iterations!r}; expected max >= min"
            )
        _require_choice(owner, "norm", self.norm, tuple(NORMS))
        _require_choice(owner, "on_nonconvergence", self.on_nonconvergence, _ON_NONCONVERGENCE)
        if self.convergence is not None and not isinstance(self.convergence, ConvergenceMeasure):
            raise ValueError(
                f"coupling option 'convergence' must be a ConvergenceMeasure; "
                f"got {self.convergence!r}"
            )
        if scheme_cls.implicit and self.convergence is None and all(
            getattr(self, k) is None for k in ("relative_tolerance", "absolute_tolerance",
                                               "y_relative_tolerance", "y_absolute_tolerance")
        ):
            raise ValueError(
                "coupling options 'relative_tolerance', 'absolute_tolerance', "
                "'y_relative_tolerance' and 'y_absolute_tolerance' are all None; expected at "
                f"least one tolerance (or 'convergence') for scheme {self.scheme!r}"
            )
        self.build_acceleration()  # validates acceleration_options early

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any]) -> CouplingConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys raise ValueError."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ValueError(
                f"unknown coupling option(s) {', '.join(map(repr, unknown))}; expected any of "
                f"{', '.join(sorted(known))}"
            )
        return cls(**options)

    @property
    def iterates(self) -> bool:
        """Whether the scheme iterates within a step (False for ``"explicit"``)."""
        return _resolve(SCHEMES, self.scheme, CouplingScheme, "scheme").implicit

    @property
    def scheme_name(self) -> str:
        """Registry key of the scheme (a name or a registered class), else its class name."""
        return _registry_name(SCHEMES, self.scheme)

    @property
    def acceleration_name(self) -> str:
        """Registry key of the acceleration (a name or a registered class), else its class name."""
        return _registry_name(ACCELERATIONS, self.acceleration)

    def build_scheme(self) -> CouplingScheme:
        """A new instance of the configured scheme."""
        return _resolve(SCHEMES, self.scheme, CouplingScheme, "scheme")()

    def build_acceleration(self) -> Acceleration:
        """A new instance of the configured acceleration."""
        cls = _resolve(ACCELERATIONS, self.acceleration, Acceleration, "acceleration")
        params = inspect.signature(cls).parameters
        takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
        unknown = sorted(k for k in self.acceleration_options if k not in params)
        if unknown and not takes_any:
            accepted = sorted(k for k, p in params.items()
                              if p.kind is inspect.Parameter.KEYWORD_ONLY)
            raise ValueError(
                f"coupling option 'acceleration_options' has unknown key(s) "
                f"{', '.join(map(repr, unknown))} for acceleration {self.acceleration!r}; "
                f"expected any of {', '.join(accepted)}"
            )
        return cls(**dict(self.acceleration_options))

    def build_convergence(self) -> ConvergenceMeasure:
        """The combined measure: every given tolerance and ``min_iterations``."""
        if self.convergence is not None:
            return AllOf(MinIterations(self.min_iterations), self.convergence)
        y_rel, y_abs = self.y_relative_tolerance, self.y_absolute_tolerance
        scheme_cls = _resolve(SCHEMES, self.scheme, CouplingScheme, "scheme")
        if scheme_cls.iterates_y and y_rel is None and y_abs is None:
            y_rel, y_abs = self.relative_tolerance, self.absolute_tolerance
        measures: list[ConvergenceMeasure] = [MinIterations(self.min_iterations)]
        if self.relative_tolerance is not None:
            measures.append(RelativeConvergence(self.relative_tolerance, "x", self.norm))
        if self.absolute_tolerance is not None:
            measures.append(AbsoluteConvergence(self.absolute_tolerance, "x", self.norm))
        if y_rel is not None:
            measures.append(RelativeConvergence(y_rel, "y", self.norm))
        if y_abs is not None:
            measures.append(AbsoluteConvergence(y_abs, "y", self.norm))
        return AllOf(*measures)


def _is_gauss_seidel(scheme_cls) -> bool:
    return SCHEMES.get("gauss-seidel") is scheme_cls or issubclass(scheme_cls, SCHEMES["gauss-seidel"])
