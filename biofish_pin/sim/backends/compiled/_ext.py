"""The extension module ``biofish_pin._core`` (built by ``pip install`` from ``cpp/``), and the
backend names."""

from __future__ import annotations

from typing import Any

from ....exceptions import BackendError, InvalidParameterError

try:  # the extension is built by `pip install` (scikit-build-core, cpp/)
    import biofish_pin._core as _loaded  # type: ignore[import-not-found]
except ImportError as _err:  # pragma: no cover - exercised only without a build
    _loaded = None
    IMPORT_ERROR: str | None = str(_err)
else:
    IMPORT_ERROR = None

#: The extension module, or None when it is not built.
core: Any = _loaded

#: Backend names accepted by the simulator, the scenario and the CLI.
BACKENDS = ("auto", "compiled", "python")


def available() -> bool:
    """True when the compiled extension is importable."""
    return core is not None


def require() -> Any:
    """The extension module; :class:`BackendError` when it is not built."""
    if core is None:
        raise BackendError("the compiled core", f"the extension is not built ({IMPORT_ERROR})")
    return core


def check_backend(name: str) -> str:
    """Return ``name`` after checking it is one of :data:`BACKENDS`."""
    if name not in BACKENDS:
        raise InvalidParameterError("backend", name, f"one of {BACKENDS}")
    if name == "compiled":
        require()
    return name
