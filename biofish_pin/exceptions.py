"""Exception hierarchy of :mod:`biofish_pin`.

Every error the package raises on purpose derives from :class:`BiofishError`,
and the input-validation errors also derive from the matching builtin
(``ValueError``), so ``except ValueError`` keeps working for callers that do not
know this package.
"""

from __future__ import annotations

from typing import Any


def _rebuild(cls: type[BiofishError], args: tuple, state: dict) -> BiofishError:
    """Unpickle a :class:`BiofishError` without calling its ``__init__`` again."""
    err = cls.__new__(cls)
    Exception.__init__(err, *args)
    err.__dict__.update(state)
    return err


class BiofishError(Exception):
    """Base class of every error raised by biofish_pin.

    Every subclass survives pickling (a typed error raised in a worker process reaches the
    caller as itself, with its attributes), whatever its ``__init__`` takes.
    """

    def __reduce__(self) -> tuple[Any, tuple[type[BiofishError], tuple, dict]]:
        return (_rebuild, (type(self), self.args, dict(self.__dict__)))


class InvalidParameterError(BiofishError, ValueError):
    """A parameter has a value outside its admissible set.

    Attributes:
        name: Name of the offending parameter.
        value: The value that was given.
        expected: Human-readable description of what was expected.
    """

    def __init__(self, name: str, value: Any, expected: str) -> None:
        self.name = name
        self.value = value
        self.expected = expected
        super().__init__(f"invalid {name}={value!r}: expected {expected}")


class DimensionError(BiofishError, ValueError):
    """An array has the wrong shape.

    Attributes:
        name: Name of the offending array.
        shape: Shape that was given.
        expected: Shape that was expected.
    """

    def __init__(self, name: str, shape: tuple[int, ...], expected: tuple[int, ...]) -> None:
        self.name = name
        self.shape = shape
        self.expected = expected
        super().__init__(f"wrong shape for {name}: expected {expected}, got {shape}")


class ModelLoadError(BiofishError, ValueError):
    """A file (a robot description, a parameter sheet, a sweep spec) could not be found or
    parsed.

    Attributes:
        path: The path that was tried.
        what: what the file was meant to be.
    """

    def __init__(self, path: Any, reason: str, what: str = "robot description") -> None:
        self.path, self.what = path, what
        super().__init__(f"cannot load {what} {str(path)!r}: {reason}")


class BackendError(BiofishError, ValueError):
    """The compiled backend was asked to run something it has no compiled form of.

    Attributes:
        part: the object without a compiled form (a force model, controller, current, ...).
    """

    def __init__(self, part: Any, reason: str) -> None:
        self.part = part
        super().__init__(f"no compiled form for {part!r}: {reason} (use backend='python')")


class SimulationDiverged(BiofishError, RuntimeError):
    """A simulation left its admissible state set (non-finite or out of bounds).

    Attributes:
        time: Simulation time at which divergence was detected [s].
        step: Index of the control step at which divergence was detected.
        reason: What was detected, e.g. ``"non-finite v"`` or ``"|q| > 1e3"``.
        result: The :class:`~biofish_pin.sim.simulator.SimulationResult` holding
            every sample computed before divergence.
    """

    def __init__(self, time: float, step: int, reason: str, result: Any = None) -> None:
        self.time = time
        self.step = step
        self.reason = reason
        self.result = result
        super().__init__(f"simulation diverged at t={time:.6g} s (control step {step}): {reason}")


class StudyError(BiofishError, RuntimeError):
    """A sweep cannot go on: a results folder of another spec, or a task that failed.

    A diverged run is never a StudyError: it is a result (its row says so).
    """


class PluginError(BiofishError, RuntimeError):
    """A registered plug-in (an entry point) cannot be used: it failed to import, its
    factory raised, or it returned the wrong type.  The built-ins are never affected.

    Attributes:
        entry_point: the entry point, ``"group:name = module:attr"``.
    """

    def __init__(self, entry_point: str, reason: str) -> None:
        self.entry_point = entry_point
        super().__init__(f"plug-in {entry_point!r} is broken: {reason}")


class ResetNeeded(BiofishError, RuntimeError):
    """An environment was stepped before ``reset()``, after its episode ended (terminated
    or truncated) or after ``close()``: call ``reset()`` (Gymnasium's contract)."""


class SensingWarning(UserWarning):
    """A sensing set-up that runs but is known to mislead: e.g. the difference estimator over a
    velocity held for many control steps between a slow sensor's samples."""
