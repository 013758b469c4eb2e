"""Domain errors and their mapping to exit codes and one-line messages.

This module imports nothing else of the package, so every layer can raise these errors without
pulling in the models or the scenario schema.
"""
from __future__ import annotations

from typing import Any


class ScenarioError(ValueError):
    """A scenario is invalid. ``str(err)`` is the one message shown to the user (exit code 2).

    Parameters
    ----------
    path : str
        Key path in the scenario (``train.speed_kmh``).
    value : object
        The offending value.
    expected : str
        What was expected, in words.
    """

    def __init__(self, path: str, value: Any, expected: str):
        self.path, self.value, self.expected = path, value, expected
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"scenario key '{path}': got {shown}, expected {expected}")

    def __reduce__(self):  # picklable, so a failure in a study worker reaches the parent intact
        return (type(self), (self.path, self.value, self.expected))


class RunFailed(RuntimeError):
    """A computation failed (divergence, FMU fault, non-convergence); the message says where.

    Parameters
    ----------
    message : str
        One line naming the step, the time and the cause.
    partial : object, optional
        What was computed before the failure (a passage result), for the run's output folder.
    """

    def __init__(self, message: str = "", partial: Any = None):
        super().__init__(message)
        self.partial = partial


def classify(exc: BaseException) -> tuple[int, str]:
    """Exit code (2 bad input, 1 failed computation) and the message for an exception."""
    if isinstance(exc, ScenarioError):
        return 2, str(exc)
    if isinstance(exc, RunFailed):
        return 1, str(exc)
    if isinstance(exc, (ValueError, KeyError, FileNotFoundError)):
        return 2, str(exc).strip("'\"")
    if isinstance(exc, OSError):
        return 1, f"{exc.strerror or exc}: {exc.filename or ''}".strip(": ")
    if isinstance(exc, MemoryError):
        return 1, "out of memory"
    return 1, f"internal error ({type(exc).__name__}): {exc}"
