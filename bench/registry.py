"""Method registry: in-tree decorator, installed entry points, and ``file.py:Class`` specs.

Three ways to make a method known, all resolved by :func:`load_method`:

1. In-tree: a module in the ``methods`` package decorates its class with
   :func:`register_method`. Modules whose name starts with ``_`` (the template) are not
   imported. Adding a method is one new file.
2. Installed packages: an entry point in the group ``ineqbench.methods`` whose name is the
   registry name and whose object is the Method subclass.
3. Ad hoc: ``"path/to/file.py:Class"`` or ``"package.module:Class"`` wherever a method
   name is accepted.

A module that fails to import, or whose optional dependencies (``Method.requires``) are
missing, is listed as unavailable with the reason; the other methods keep working.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import pkgutil
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from bench.contract import Method

ENTRY_POINT_GROUP = "ineqbench.methods"

_REGISTRY: dict[str, type[Method]] = {}
_BROKEN: dict[str, str] = {}  # module or entry point -> import error
_SOURCES: dict[str, str | None] = {}  # registry name -> resolved source file of its class
_DISCOVERED = False

M = TypeVar("M", bound=type[Method])


class UnknownMethodError(KeyError):
    """A method name that no registry, entry point or spec resolves."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class MethodInfo:
    """One row of ``python -m bench list methods``."""

    name: str
    family: str
    available: bool
    reason: str
    description: str
    source: str


def _source_file(cls: type) -> str | None:
    """Resolved path of the file defining ``cls``, or None when it cannot be found."""
    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    if not path:
        return None
    try:
        return str(Path(path).resolve())
    except OSError:
        return None


def _same_definition(name: str, new: type) -> bool:
    """True when ``new`` is the class registered as ``name`` re-executed.

    Loading one ``file.py:Class`` spec twice executes the file again under a new module
    object (and possibly a new module name), creating a new class object; it is the same
    definition when the qualified name and the resolved source file (recorded when ``name``
    was first registered) agree, whatever ``__module__`` is.
    """
    old = _REGISTRY[name]
    if old.__qualname__ != new.__qualname__:
        return False
    src = _source_file(new)
    return src is not None and src == _SOURCES.get(name)


def register_method(
    name: str, *, family: str, description: str, requires: tuple[str, ...] = ()
) -> Callable[[M], M]:
    """Class decorator registering a Method subclass under ``name``.

    Registering a name again with the same class definition re-executed (same qualified name
    and same source file, e.g. a ``file.py:Class`` spec loaded twice) replaces the old class;
    any other second registration of a name raises ValueError.

    Args:
        name: registry name (``family.backend`` for variants, e.g. ``cascade_qp.osqp``).
        family: method family shown in listings and reports.
        description: one line of description.
        requires: importable module names of optional dependencies.
    """

    def deco(cls: M) -> M:
        if not (isinstance(cls, type) and issubclass(cls, Method)):
            raise TypeError(f"@register_method({name!r}) must decorate a Method subclass")
        old = _REGISTRY.get(name)
        if old is not None and old is not cls and not _same_definition(name, cls):
            raise ValueError(
                f"method name {name!r} is registered twice ({old.__module__} and {cls.__module__})"
            )
        cls.name = name
        cls.family = family
        cls.description = description
        cls.requires = tuple(requires)
        _REGISTRY[name] = cls
        _SOURCES[name] = _source_file(cls)
        return cls

    return deco


def discover(force: bool = False) -> None:
    """Import every in-tree method module and load the installed entry points (once)."""
    global _DISCOVERED
    if _DISCOVERED and not force:
        return
    _DISCOVERED = True
    import methods

    for mod in sorted(pkgutil.iter_modules(methods.__path__), key=lambda m: m.name):
        if mod.name.startswith("_"):
            continue
        modname = f"methods.{mod.name}"
        try:
            importlib.import_module(modname)
        except Exception as exc:  # a broken plugin must not break the others
            _BROKEN[modname] = f"{type(exc).__name__}: {exc}"
    try:
        eps = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    except Exception as exc:  # pragma: no cover - metadata backend failure
        _BROKEN[ENTRY_POINT_GROUP] = f"{type(exc).__name__}: {exc}"
        return
    for ep in eps:
        if ep.name in _REGISTRY:
            continue
        try:
            cls = ep.load()
        except Exception as exc:
            _BROKEN[f"entry point {ep.name} ({ep.value})"] = f"{type(exc).__name__}: {exc}"
            continue
        if not (isinstance(cls, type) and issubclass(cls, Method)):
            _BROKEN[f"entry point {ep.name} ({ep.value})"] = "does not name a Method subclass"
            continue
        if not getattr(cls, "name", ""):
            cls.name = ep.name
        _REGISTRY.setdefault(ep.name, cls)


def missing_requirements(cls: type[Method]) -> list[str]:
    """Optional dependencies of ``cls`` that cannot be imported."""
    return [r for r in cls.requires if importlib.util.find_spec(r) is None]


def registered() -> dict[str, type[Method]]:
    """All registered methods by name (available or not)."""
    discover()
    return dict(sorted(_REGISTRY.items()))


def broken() -> dict[str, str]:
    """Plugins that failed to import, with their errors."""
    discover()
    return dict(_BROKEN)


def available_names() -> list[str]:
    """Names of the registered methods whose optional dependencies are installed."""
    return [n for n, c in registered().items() if not missing_requirements(c)]


def list_methods() -> list[MethodInfo]:
    """Every known method with its availability, plus broken plugins."""
    rows = []
    for name, cls in registered().items():
        missing = missing_requirements(cls)
        rows.append(
            MethodInfo(
                name=name,
                family=cls.family,
                available=not missing,
                reason=f"missing optional dependency: {', '.join(missing)}" if missing else "",
                description=cls.description,
                source=cls.__module__,
            )
        )
    for where, err in broken().items():
        rows.append(
            MethodInfo(
                name=where,
                family="?",
                available=False,
                reason=f"failed to import: {err}",
                description="",
                source=where,
            )
        )
    return rows


def _load_spec(spec: str) -> type[Method]:
    target, _, clsname = spec.rpartition(":")
    if target.endswith(".py") or "/" in target or "\\" in target:
        path = Path(target).expanduser().resolve()
        if not path.is_file():
            raise UnknownMethodError(f"method spec {spec!r}: no such file {str(path)!r}")
        modname = f"ineqbench_plugin_{path.stem}_{abs(hash(str(path))) & 0xFFFFFF:x}"
        mspec = importlib.util.spec_from_file_location(modname, path)
        if mspec is None or mspec.loader is None:
            raise UnknownMethodError(f"method spec {spec!r}: cannot import {str(path)!r}")
        module = importlib.util.module_from_spec(mspec)
        sys.modules[modname] = module
        try:
            mspec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[modname]
            raise UnknownMethodError(
                f"method spec {spec!r}: importing {str(path)!r} failed:\n"
                + "".join(traceback.format_exception_only(exc))
            ) from exc
    else:
        try:
            module = importlib.import_module(target)
        except Exception as exc:
            raise UnknownMethodError(
                f"method spec {spec!r}: importing module {target!r} failed: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
    cls = getattr(module, clsname, None)
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise UnknownMethodError(
            f"method spec {spec!r}: {clsname!r} is not a Method subclass in {target!r}"
        )
    if not getattr(cls, "name", ""):
        cls.name = spec
    return cls


def load_method(spec: str) -> type[Method]:
    """Resolve a registry name, entry-point name, ``file.py:Class`` or ``module:Class``.

    Raises:
        UnknownMethodError: with the list of available names when nothing matches, or the
            import error of a spec, or the missing dependency of an unavailable method.
    """
    if ":" in spec:
        return _load_spec(spec)
    methods = registered()
    if spec not in methods:
        avail = ", ".join(methods) or "(none)"
        msg = f"{spec!r} is not a method; available: {avail}"
        if _BROKEN:
            msg += "; failed to import: " + ", ".join(_BROKEN)
        raise UnknownMethodError(msg)
    cls = methods[spec]
    missing = missing_requirements(cls)
    if missing:
        raise UnknownMethodError(
            f"method {spec!r} is unavailable: missing optional dependency "
            f"{', '.join(missing)} (pip install {' '.join(missing)})"
        )
    return cls


def make_method(spec: str, **params: object) -> Method:
    """Instantiate the method named by ``spec`` with its parameters."""
    return load_method(spec)(**params)
