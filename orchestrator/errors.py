"""Domain errors and their mapping to exit codes and one-line messages.

Exit codes go by class: the project's own input errors (:class:`ScenarioError`, the models'
:class:`~trainbridge.models.checks.ModelInputError`, a :class:`RunFailed` marked ``bad_input``)
are bad input, exit code 2; anything else, a ``ValueError`` or ``KeyError`` of the code
included, is a failed computation, exit code 1. This module imports nothing of the package but
the models' small argument checks, so every layer can raise these errors without pulling in
the models or the scenario schema.
"""
from __future__ import annotations

import pickle

from typing import Any

from trainbridge.models.checks import ModelInputError

#: Exit code of bad input (the message names what to change).
EXIT_BAD_INPUT = 2
#: Exit code of a failed computation.
EXIT_FAILED = 1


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
        super().__init__(f"{_what(path)} '{path}': got {shown}, expected {expected}")

    def __reduce__(self):  # picklable, so a failure in a study worker reaches the parent intact
        return (type(self), (self.path, self.value, self.expected), self.__dict__)


def _what(path: str) -> str:
    """What a :class:`ScenarioError`'s ``path`` names: a command-line option (``--out``), the scenario
    file argument (``<file>``) or a key of the scenario."""
    if path.startswith("-"):
        return "option"
    if path.startswith("<") and path.endswith(">"):
        return "argument"
    return "scenario key"


def rebuild_exception(cls: type, args: tuple, state: dict) -> BaseException:
    """Unpickle an exception without calling its ``__init__`` (whatever its signature).

    Parameters
    ----------
    cls : type
        The exception class.
    args : tuple
        Its ``args`` (the message).
    state : dict
        Its attributes (``__dict__``).
    """
    exc = cls.__new__(cls, *args)
    exc.args = args
    exc.__dict__.update(state)
    return exc


class RunFailed(RuntimeError):
    """A computation failed (divergence, FMU fault, non-convergence); the message says where.

    Parameters
    ----------
    message : str
        One line naming the step, the time and the cause.
    partial : object, optional
        What was computed before the failure (a passage result), for the run's output folder.
    """

    #: True for a failure that is the input's fault, found before any result (an FMU that does
    #: not implement the interface): exit code 2, and nothing is written.
    bad_input = False

    def __init__(self, message: str = "", partial: Any = None):
        super().__init__(message)
        self.partial = partial

    def __reduce__(self):
        # The default pickling calls ``cls(*args)``, which fails for a subclass whose ``__init__``
        # takes other arguments; a study worker's failure must reach the parent intact, with
        # every attribute (``partial`` included, which is often set after construction).
        return (rebuild_exception, (type(self), self.args, self.__dict__))


_FMI_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


class FMUError(RunFailed):
    """An FMU call failed; the message names the instance, the call, the step, the time and the status.

    ``bad_input``: the FMU file is at fault (missing, unsafe, unreadable, lacking what the master
    needs), found before any result: exit code 2 (see :attr:`RunFailed.bad_input`).
    """

    def __init__(self, instance: str, call: str, status: int | str, step: int | None = None,
                 time_s: float | None = None, detail: str = "", bad_input: bool = False):
        self.instance, self.call, self.status, self.step, self.time_s = instance, call, status, step, time_s
        self.detail = detail
        if bad_input:
            self.bad_input = True
        where = f" at step {step} (t = {time_s:.4f} s)" if step is not None else ""
        st = _FMI_STATUS.get(status, status) if isinstance(status, int) else status
        super().__init__(f"FMU instance '{instance}': {call} failed{where} with status {st}"
                         + (f": {detail}" if detail else ""))


def classify(exc: BaseException) -> tuple[int, str]:
    """Exit code (:data:`EXIT_BAD_INPUT` or :data:`EXIT_FAILED`) and the one-line message for an exception.

    Only the project's input errors are bad input (see module docstring); any other exception is
    a failure, shown with its class where the message alone would not say what went wrong.
    """
    if isinstance(exc, (ScenarioError, ModelInputError)):
        return EXIT_BAD_INPUT, str(exc)
    if isinstance(exc, RunFailed):
        return (EXIT_BAD_INPUT if exc.bad_input else EXIT_FAILED), str(exc)
    if isinstance(exc, OSError):
        return EXIT_FAILED, f"{exc.strerror or exc}: {exc.filename or ''}".strip(": ")
    if isinstance(exc, MemoryError):
        return EXIT_FAILED, "out of memory"
    return EXIT_FAILED, f"internal error ({type(exc).__name__}): {str(exc).strip(chr(39) + chr(34))}"


def portable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a :class:`RunFailed` carrying its message.

    The partial result a :class:`RunFailed` may carry is dropped: a study does not store it,
    and it can be large.
    """
    if isinstance(exc, RunFailed):
        exc.partial = None
    try:
        clone = pickle.loads(pickle.dumps(exc))
        if type(clone) is type(exc) and str(clone) == str(exc):
            return exc
    except Exception:  # any failure to pickle or unpickle, whatever the exception's code raises
        pass
    return RunFailed(classify(exc)[1])
