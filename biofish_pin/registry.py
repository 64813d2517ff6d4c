"""Registries of named parts: one declaration per part, third parties through entry points.

A :class:`Registry` holds :class:`Entry` declarations of one kind (controllers, force models,
nominal families, references).  Each entry says once what every other layer needs: its name,
its label for tables and figures, its parameters (:class:`Param`: default, unit, meaning), the
Python object it builds, and, when it has one, its compiled translator.  The CLI choices and
help, the tables and figures, the sweep axes and their validation read the registries; no other
list of names exists.

Third-party packages register through ``importlib.metadata`` entry points in the registry's
group (``biofish_pin.controllers``, ``biofish_pin.force_models``, ``biofish_pin.nominals``,
``biofish_pin.paths``).  An entry point names either an :class:`Entry` or a factory
callable (for controllers ``make(setup) -> Controller``, ``setup`` being what
:func:`biofish_pin.build_scenario` returns); the entry's name is the entry point's name.
Plug-ins are loaded on the first look-up; a broken one (import error, wrong type) raises
:class:`~biofish_pin.exceptions.PluginError` naming the entry point when it is asked for by
name, and never hides or breaks the built-ins.

This module is the lowest floor of the package: it imports nothing of biofish_pin but its
exceptions.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

from .exceptions import InvalidParameterError, PluginError

#: How a parameter's value is checked (``Param.kind``).
PARAM_KINDS = ("float", "int", "bool", "str")


@dataclass(frozen=True)
class Param:
    """One parameter of a registered part.

    Attributes:
        name: keyword of the factory (and the sweep axis / TOML key).
        default: value when not given (None: the part's own default, said in ``doc``).
        unit: SI unit, e.g. ``"1/s²"`` (``""`` when dimensionless).
        doc: one line for ``--help`` and the docs.
        kind: ``"float"``, ``"int"``, ``"bool"`` or ``"str"``.
        low: smallest admissible value of a number (inclusive unless ``strict``).
        strict: ``low`` itself is not admissible.
    """

    name: str
    default: Any = None
    unit: str = ""
    doc: str = ""
    kind: str = "float"
    low: float = -math.inf
    strict: bool = False

    def __post_init__(self) -> None:
        if self.kind not in PARAM_KINDS:
            raise InvalidParameterError(f"Param({self.name}).kind", self.kind, str(PARAM_KINDS))

    def check(self, value: Any, where: str = "") -> Any:
        """``value`` converted to the parameter's kind, or a typed error naming it."""
        name = f"{where}{self.name}"
        if value is None:
            return None
        if self.kind == "str":
            if not isinstance(value, str):
                raise InvalidParameterError(name, value, "a string")
            return value
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise InvalidParameterError(name, value, "true or false")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidParameterError(name, value, f"a number [{self.unit or '-'}]")
        if self.kind == "int":
            if not math.isfinite(value) or float(value) != int(value):
                raise InvalidParameterError(name, value, f"a finite integer [{self.unit or '-'}]")
            value = int(value)
        else:
            value = float(value)
        rel = ">" if self.strict else ">="
        if not math.isfinite(value) or value < self.low or (self.strict and value == self.low):
            bound = "" if self.low == -math.inf else f" {rel} {self.low:g}"
            raise InvalidParameterError(name, value, f"a finite number{bound} [{self.unit or '-'}]")
        return value

    def from_text(self, text: str, where: str = "") -> Any:
        """``text`` (a command line's) read as the parameter's kind and checked
        (:meth:`check`): a number, ``true``/``false`` or a string."""
        name = f"{where}{self.name}"
        if self.kind == "str":
            return self.check(text, where)
        if self.kind == "bool":
            flag = text.strip().lower()
            if flag not in ("true", "false"):
                raise InvalidParameterError(name, text, "true or false")
            return flag == "true"
        try:
            value: float = int(text) if self.kind == "int" else float(text)
        except ValueError:
            kind = "an integer" if self.kind == "int" else "a number"
            raise InvalidParameterError(name, text, f"{kind} [{self.unit or '-'}]") from None
        return self.check(value, where)

    def describe(self) -> str:
        """``name=default [unit]: doc`` for help texts."""
        unit = f" [{self.unit}]" if self.unit else ""
        default = "" if self.default is None else f"={self.default!r}"
        return f"{self.name}{default}{unit}: {self.doc}"


@dataclass(frozen=True)
class Entry:
    """The one declaration of a registered part.

    Attributes:
        name: the registry key (``snake_case``; the CLI also accepts ``-`` for ``_``).
        factory: builds the part; its signature depends on the registry (controllers:
            ``factory(setup, **params)``).
        label: display name in tables and figures (default: ``name``).
        params: the factory's keyword parameters.
        cls: the Python class the factory returns (None when it varies).
        translator: turns an instance into the compiled core's numbers (None: no compiled
            form; the part then runs in Python over the compiled loop where it can).
        doc: one line for ``--help`` and the docs.
        origin: ``"builtin"`` or the entry point ``"group:name = value"`` it came from.
        options: registry-specific facts (e.g. ``{"has_inertia": True}``).
    """

    name: str
    factory: Callable[..., Any]
    label: str = ""
    params: tuple[Param, ...] = ()
    cls: type | None = None
    translator: Callable[..., Any] | None = None
    doc: str = ""
    origin: str = "builtin"
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise InvalidParameterError("name", self.name, "a Python identifier")
        if not callable(self.factory):
            raise InvalidParameterError(f"{self.name}.factory", self.factory, "a callable")
        if not self.label:
            object.__setattr__(self, "label", self.name)
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"{self.name}.params", names, "distinct names")

    def param(self, name: str) -> Param:
        """The parameter called ``name``."""
        for p in self.params:
            if p.name == name:
                return p
        raise InvalidParameterError(
            f"{self.name} parameter", name, f"one of {[p.name for p in self.params]}"
        )

    def check_params(self, values: dict[str, Any]) -> dict[str, Any]:
        """``values`` checked against :attr:`params` (unknown keys are refused)."""
        known = {p.name: p for p in self.params}
        out = {}
        for key, value in values.items():
            if key not in known:
                raise InvalidParameterError(
                    f"{self.name} parameter", key, f"one of {sorted(known)} (or none)"
                )
            out[key] = known[key].check(value, f"{self.name}.")
        return out

    def build(self, *args: Any, **params: Any) -> Any:
        """``factory(*args, **params)`` with the parameters checked and the result's type too."""
        return self.factory(*args, **self.check_params(params))


#: Every registry made (one per kind of part: controllers, force models, vehicles, ...), in
#: the order they were made: :func:`plugins` reads them.
REGISTRIES: list[Registry] = []


def plugins() -> list[dict[str, str | None]]:
    """The parts other packages registered through entry points, with where they came from:
    one row per part (``registry``: its kind, ``name``, ``origin``: the entry point,
    ``distribution`` and ``version``: the installed package that declared it, None when
    unknown). A results manifest records them. (A part registered in the session with
    :meth:`Registry.register` is not a package's and is not listed.)"""
    from importlib import metadata

    out: list[dict[str, str | None]] = []
    for reg in REGISTRIES:
        for entry in reg._entries.values():
            if entry.origin == "builtin":
                continue
            dist = version = None
            group = entry.origin.partition(":")[0]
            for ep in metadata.entry_points(group=group) if group else ():
                if f"{ep.group}:{ep.name}" in entry.origin and ep.dist is not None:
                    dist, version = ep.dist.name, ep.dist.version
            out.append({"registry": reg.kind, "name": entry.name, "origin": entry.origin,
                        "distribution": dist, "version": version})  # fmt: skip
    return out


class Registry:
    """The registered parts of one kind, by name.

    Args:
        kind: what is registered (``"controller"``), for messages.
        group: the entry-point group of third-party plug-ins.
        base: the class every built part must be an instance of (checked on build).
        adapt: turns a plug-in's entry-point object (a factory) into an :class:`Entry`.
    """

    def __init__(
        self,
        kind: str,
        group: str,
        base: type | None = None,
        adapt: Callable[[str, Any, str], Entry] | None = None,
    ) -> None:
        self.kind = kind
        self.group = group
        self.base = base
        self._adapt = adapt or (lambda name, obj, origin: Entry(name, obj, origin=origin))
        self._entries: dict[str, Entry] = {}
        self._broken: dict[str, PluginError] = {}
        self._loaded = False
        REGISTRIES.append(self)

    # -- declaring
    def register(self, entry: Entry | None = None, /, *, replace: bool = False, **kw: Any) -> Entry:
        """Declare a part: ``register(Entry(...))`` or ``register(name=..., factory=...)``.

        Raises:
            InvalidParameterError: the name is taken (pass ``replace=True`` to override).
        """
        if entry is None:
            entry = Entry(**kw)
        elif kw:
            raise InvalidParameterError("register", kw, "an Entry or keywords, not both")
        if not isinstance(entry, Entry):
            raise InvalidParameterError("entry", type(entry).__name__, "a registry Entry")
        if entry.name in self._entries and not replace:
            raise InvalidParameterError(
                f"{self.kind} name", entry.name, "a name not registered yet (or replace=True)"
            )
        self._entries[entry.name] = entry
        self._broken.pop(entry.name, None)
        return entry

    def unregister(self, name: str) -> None:
        """Remove a registered part (tests, notebooks)."""
        self._entries.pop(self.key(name), None)

    # -- plug-ins
    def load_plugins(self, *, reload: bool = False) -> None:
        """Read the entry points of :attr:`group` (once; ``reload=True`` reads them again).

        A plug-in never replaces a part silently: its :class:`Entry` must carry its entry
        point's name, a built-in's name is refused, and two plug-ins of one name are both
        refused (each :class:`~biofish_pin.exceptions.PluginError` names the other). The
        explicit override is Python's ``register(entry, replace=True)``. What a plug-in prints
        while it is imported goes to stderr (a command's ``--json`` stdout stays JSON), and a
        ``SystemExit`` at its import is a broken plug-in, not the end of the command.
        """
        if self._loaded and not reload:
            return
        self._loaded = True
        self._broken = {}
        loaded: dict[str, str] = {}  # name -> origin of the plug-in that declared it
        for ep in importlib.metadata.entry_points(group=self.group):
            origin = f"{self.group}:{ep.name} = {ep.value}"
            name = self.key(ep.name)
            if name in self._entries and self._entries[name].origin == "builtin":
                self._broken[name] = PluginError(
                    origin, f"the name {ep.name!r} is a built-in {self.kind}"
                )
                continue
            try:
                with contextlib.redirect_stdout(sys.stderr):
                    obj = ep.load()
                    entry = obj if isinstance(obj, Entry) else self._adapt(ep.name, obj, origin)
                if not isinstance(entry, Entry):
                    raise TypeError(f"gave {type(entry).__name__}, not an Entry")
                if self.key(entry.name) != name:
                    raise TypeError(
                        f"its Entry is named {entry.name!r}, not the entry point's name "
                        f"{ep.name!r} (a plug-in declares the name it is found by)"
                    )
                if entry.origin == "builtin":
                    entry = replace(entry, origin=origin)
            except (Exception, SystemExit) as err:  # a broken plug-in never breaks the rest
                self._broken[name] = PluginError(origin, f"{type(err).__name__}: {err}")
                continue
            if name in loaded:  # two distributions declare one name: neither wins
                first = loaded[name]
                self._entries.pop(name, None)
                self._broken[name] = PluginError(
                    origin, f"the name {ep.name!r} is also declared by {first}"
                )
                continue
            if name in self._broken:
                continue  # an earlier plug-in of this name is broken: the name stays refused
            loaded[name] = origin
            self._entries[name] = entry

    def broken(self) -> dict[str, PluginError]:
        """The plug-ins that failed to load, by name, with why."""
        self.load_plugins()
        return dict(self._broken)

    # -- looking up
    @staticmethod
    def key(name: str) -> str:
        """The registry key of ``name`` (the CLI spelling ``ctc-pd`` is accepted)."""
        return name.replace("-", "_") if isinstance(name, str) else name

    def names(self) -> tuple[str, ...]:
        """Registered names, built-ins first, in declaration order."""
        self.load_plugins()
        return tuple(self._entries)

    def cli_names(self) -> tuple[str, ...]:
        """:meth:`names` in the CLI spelling (``-`` for ``_``)."""
        return tuple(n.replace("_", "-") for n in self.names())

    def get(self, name: str) -> Entry:
        """The entry of ``name``.

        Raises:
            PluginError: ``name`` is a plug-in that failed to load.
            InvalidParameterError: nothing of that name is registered.
        """
        self.load_plugins()
        key = self.key(name)
        if isinstance(key, str) and key in self._entries:
            return self._entries[key]
        if isinstance(key, str) and key in self._broken:
            raise self._broken[key]
        raise InvalidParameterError(self.kind, name, f"one of {self.names()}")

    def __contains__(self, name: object) -> bool:
        self.load_plugins()
        return isinstance(name, str) and self.key(name) in self._entries

    def __iter__(self) -> Iterator[Entry]:
        self.load_plugins()
        return iter(list(self._entries.values()))

    def label(self, name: str) -> str:
        """The display label of ``name``."""
        return self.get(name).label

    def for_class(self, cls: type) -> Entry | None:
        """The entry whose :attr:`Entry.cls` is exactly ``cls`` (a subclass is another part)."""
        for e in self._entries.values():
            if e.cls is cls:
                return e
        return None

    def build(self, name: str, *args: Any, **params: Any) -> Any:
        """Build the part ``name``; the result is checked against :attr:`base`.

        Raises:
            PluginError: a plug-in's factory failed or returned the wrong type.
        """
        entry = self.get(name)
        try:
            obj = entry.build(*args, **params)
        except InvalidParameterError:
            raise
        except Exception as err:
            if entry.origin == "builtin":
                raise
            raise PluginError(
                entry.origin, f"its factory raised {type(err).__name__}: {err}"
            ) from err
        if self.base is not None and not isinstance(obj, self.base):
            raise PluginError(
                entry.origin,
                f"its factory returned {type(obj).__name__}, not a {self.base.__name__}",
            )
        return obj

    def api(self) -> tuple[Callable[..., Any], ...]:
        """``(names, get, register, unregister, build, label)``: what a registry module
        exposes at its top level (``bf.controllers.names()``, ...)."""
        return self.names, self.get, self.register, self.unregister, self.build, self.label

    def describe(self) -> str:
        """A line per entry (``name (label): doc``) and an indented line per parameter, for
        ``--help``."""
        lines = []
        for e in self:
            lines.append(f"  {e.name.replace('_', '-')} ({e.label}): {e.doc}")
            lines += [f"      {p.describe()}" for p in e.params]
        return "\n".join(lines)
