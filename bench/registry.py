"""Registries of the framework: methods (and their named variants), scenarios, suites, oracles.

``bench`` never imports a concrete method or scenario module by name. It finds plug-ins:

1. Plug-in packages: every entry point of the group ``ineqbench.plugins`` names a module or
   package; importing it (and, for a package, every submodule whose name does not start
   with ``_``, recursively) runs its registration decorators. This project's own
   ``methods`` and ``scenarios`` packages are registered that way in ``pyproject.toml``.
   The environment variable ``INEQBENCH_PLUGINS`` (comma-separated module names) adds
   packages that are not installed (a package under development, the tests). Adding a
   method is one new file in such a package.
2. Installed method packages: an entry point in the group ``ineqbench.methods`` whose name
   is the registry name and whose object is the Method subclass.
3. Ad hoc: ``"path/to/file.py:Class"`` or ``"package.module:Class"`` wherever a method
   name is accepted.

Named variants (:func:`register_variant`) are a registered method with fixed parameters,
accepted wherever a method name is, as is the inline form ``name[key=value, ...]``.

A module that fails to import, or whose optional dependencies (``Method.requires``) are
missing, is listed as unavailable with the reason; the other methods keep working.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.metadata
import importlib.util
import os
import pkgutil
import sys
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from bench.contract import Method, Oracle
from bench.scenario import ScenarioPlugin, Suite

ENTRY_POINT_GROUP = "ineqbench.methods"

_REGISTRY: dict[str, type[Method]] = {}
_BROKEN: dict[str, str] = {}  # module or entry point -> import error
_SOURCES: dict[str, str | None] = {}  # registry name -> resolved source file of its class
_DISCOVERED = False

M = TypeVar("M", bound=type[Method])
OC = TypeVar("OC", bound=type[Oracle])
SP = TypeVar("SP", bound=ScenarioPlugin)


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
    name: str,
    *,
    family: str,
    description: str,
    requires: tuple[str, ...] = (),
    tags: tuple[str, ...] = (),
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
        tags: selection tags: suites choose methods by tag (``compared`` for the
            committed comparison, ``continuity`` for the rate sweep, ``paper_figures``
            for the methods whose paper figures 6-8 the report draws, ``perf_reference``
            for the method perf ratios are given against).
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
        cls.tags = tuple(tags)
        _REGISTRY[name] = cls
        _SOURCES[name] = _source_file(cls)
        return cls

    return deco


PLUGIN_GROUP = "ineqbench.plugins"
PLUGIN_ENV = "INEQBENCH_PLUGINS"


def _import_tree(modname: str) -> None:
    """Import ``modname`` and, for a package, its public submodules (recursively).

    A module that fails to import is recorded in :func:`broken` with its error; the others
    keep loading.
    """
    try:
        module = importlib.import_module(modname)
    except Exception as exc:  # a broken plugin must not break the others
        _BROKEN[modname] = f"{type(exc).__name__}: {exc}"
        return
    path = getattr(module, "__path__", None)
    if path is None:
        return
    for sub in sorted(pkgutil.iter_modules(path), key=lambda m: m.name):
        if not sub.name.startswith("_"):
            _import_tree(f"{modname}.{sub.name}")


def plugin_modules() -> list[str]:
    """Plug-in module names: the ``ineqbench.plugins`` entry points, then ``INEQBENCH_PLUGINS``."""
    names: list[str] = []
    try:
        eps = list(importlib.metadata.entry_points(group=PLUGIN_GROUP))
    except Exception as exc:  # pragma: no cover - metadata backend failure
        _BROKEN[PLUGIN_GROUP] = f"{type(exc).__name__}: {exc}"
        eps = []
    for ep in sorted(eps, key=lambda e: e.name):
        names.append(ep.value.split(":")[0].strip())
    extra = os.environ.get(PLUGIN_ENV, "")
    names += [m.strip() for m in extra.split(",") if m.strip()]
    return list(dict.fromkeys(names))


def discover(force: bool = False) -> None:
    """Import every plug-in package and load the installed method entry points (once)."""
    global _DISCOVERED
    if _DISCOVERED and not force:
        return
    _DISCOVERED = True
    for modname in plugin_modules():
        _import_tree(modname)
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
    """Names of the registered methods and variants whose optional dependencies are installed."""
    return method_names()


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
    for name, v in variants().items():
        base = _REGISTRY.get(v.base)
        missing = missing_requirements(base) if base is not None else [v.base]
        params = ", ".join(f"{k}={val!r}" for k, val in v.params.items())
        rows.append(
            MethodInfo(
                name=name,
                family=base.family if base is not None else "?",
                available=not missing,
                reason=f"missing optional dependency: {', '.join(missing)}" if missing else "",
                description=f"{v.description} ({v.base} with {params})",
                source=base.__module__ if base is not None else "",
            )
        )
    rows.sort(key=lambda r: r.name)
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
        names = sorted({*methods, *_VARIANTS})
        close = difflib.get_close_matches(spec, names, n=3, cutoff=0.75)
        hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
        msg = f"{spec!r} is not a method; {hint}available: {', '.join(names) or '(none)'}"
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
    """Instantiate the method (or variant, or inline ``name[key=value]``) named by ``spec``."""
    return resolve_method(spec, params).make()


# --- named variants and method specifications -------------------------------------------


@dataclass(frozen=True)
class Variant:
    """A registered method under another name with fixed parameters."""

    name: str
    base: str
    params: Mapping[str, Any]
    description: str
    tags: tuple[str, ...]


_VARIANTS: dict[str, Variant] = {}


def register_variant(
    name: str, base: str, *, description: str, tags: tuple[str, ...] = (), **params: Any
) -> Variant:
    """Register ``name`` as method ``base`` with ``params`` (e.g. ``hqp_daqp.damped``).

    Parameters are validated against the base method's table when the variant is first
    resolved (the base may be registered later in discovery order).
    """
    if name in _VARIANTS or name in _REGISTRY:
        raise ValueError(f"method name {name!r} is registered twice")
    v = Variant(name, base, dict(params), description, tuple(tags))
    _VARIANTS[name] = v
    return v


def variants() -> dict[str, Variant]:
    """All registered variants by name."""
    discover()
    return dict(sorted(_VARIANTS.items()))


@dataclass(frozen=True)
class MethodSpec:
    """A method resolved for a run: what to construct, with validated parameters.

    Attributes:
        name: the name as the user wrote it (a registry name, a variant, an inline
            ``name[key=value]`` form or a ``file.py:Class`` spec); the results' row label.
        base: the registry name (or spec) of the class.
        params: every parameter of the method, defaults filled in, validated.
        user_params: the parameters the user or the variant set (for labels and hashing).
    """

    name: str
    base: str
    params: Mapping[str, Any]
    user_params: Mapping[str, Any]

    def cls(self) -> type[Method]:
        return load_method(self.base)

    def make(self) -> Method:
        """A fresh instance (once per run)."""
        return self.cls()(**dict(self.user_params))


def parse_inline(spec: str) -> tuple[str, dict[str, Any]]:
    """Split ``name[key=value, ...]`` into the name and its parameters (TOML literals)."""
    import tomllib

    spec = spec.strip()
    if ("[" in spec) != spec.endswith("]"):
        raise UnknownMethodError(
            f"method spec {spec!r}: unbalanced brackets; write name[key=value, ...] with TOML "
            'literals (text in quotes: simetti[row_scaling="none"])'
        )
    if "[" not in spec:
        return spec, {}
    name, _, body = spec[:-1].partition("[")
    name = name.strip()
    if not name:
        raise UnknownMethodError(f"method spec {spec!r}: no method name before '['")
    try:
        table = tomllib.loads("v = {" + body + "}")["v"] if body.strip() else {}
    except tomllib.TOMLDecodeError as exc:
        raise UnknownMethodError(
            f"method spec {spec!r}: parameters must be key = TOML literal pairs separated "
            f'by commas, text in quotes (name[key="text"]) ({exc})'
        ) from None
    return name, dict(table)


def resolve_method(spec: str, params: Mapping[str, Any] | None = None) -> MethodSpec:
    """Resolve a method name, variant, inline form or file spec with extra parameters.

    Raises:
        UnknownMethodError: nothing matches (the message lists the valid names), or the
            method is unavailable.
        bench.params.ParamError: an unknown parameter or a bad value.
    """
    base, inline = parse_inline(spec) if ":" not in spec else (spec, {})
    user: dict[str, Any] = {}
    discover()
    while base in _VARIANTS:
        v = _VARIANTS[base]
        user = {**v.params, **user}
        base = v.base
    user = {**user, **inline, **dict(params or {})}
    cls = load_method(base)
    full = cls.validate_params(user)
    return MethodSpec(name=spec, base=base, params=full, user_params=user)


def method_names(tag: str | None = None, available: bool = True) -> list[str]:
    """Registered methods and variants (optionally with ``tag``; available ones only)."""
    out = []
    for name, cls in registered().items():
        if (tag is None or tag in cls.tags) and not (available and missing_requirements(cls)):
            out.append(name)
    for name, v in variants().items():
        base = _REGISTRY.get(v.base)
        if base is None or (available and missing_requirements(base)):
            continue
        if tag is None or tag in v.tags:
            out.append(name)
    return sorted(out)


def method_tags(name: str) -> tuple[str, ...]:
    """Tags of a registered method or variant (empty for specs)."""
    discover()
    if name in _VARIANTS:
        return _VARIANTS[name].tags
    cls = _REGISTRY.get(name)
    return cls.tags if cls is not None else ()


# --- scenarios, suites, oracles -----------------------------------------------------------

_SCENARIOS: dict[str, ScenarioPlugin] = {}
_SUITES: dict[str, Suite] = {}
_ORACLES: dict[str, type[Oracle]] = {}


class UnknownNameError(KeyError):
    """An unknown scenario, suite or oracle name (the message lists the valid ones)."""

    def __str__(self) -> str:
        return str(self.args[0])


def register_scenario(scenario: SP) -> SP:
    """Add a scenario (a :class:`bench.contract.ScenarioPlugin`); names are unique."""
    if scenario.name in _SCENARIOS:
        raise ValueError(f"scenario {scenario.name!r} registered twice")
    _SCENARIOS[scenario.name] = scenario
    return scenario


def register_suite(suite: Suite) -> Suite:
    """Add a suite (a selection of scenarios and methods by tag); names are unique."""
    if suite.name in _SUITES:
        raise ValueError(f"suite {suite.name!r} registered twice")
    _SUITES[suite.name] = suite
    return suite


def register_oracle(name: str) -> Callable[[OC], OC]:
    """Class decorator registering a priority-fidelity :class:`bench.contract.Oracle`."""

    def deco(cls: OC) -> OC:
        if name in _ORACLES and _ORACLES[name] is not cls:
            raise ValueError(f"oracle {name!r} registered twice")
        cls.name = name
        _ORACLES[name] = cls
        return cls

    return deco


def scenarios(tag: str | None = None) -> dict[str, ScenarioPlugin]:
    """Registered scenarios (with ``tag``, if given), in registration order."""
    discover()
    return {n: s for n, s in _SCENARIOS.items() if tag is None or tag in s.tags}


def get_scenario(name: str) -> ScenarioPlugin:
    discover()
    if name not in _SCENARIOS:
        raise UnknownNameError(f"{name!r} is not a scenario; available: {', '.join(_SCENARIOS)}")
    return _SCENARIOS[name]


def suites() -> dict[str, Suite]:
    discover()
    return dict(_SUITES)


def get_suite(name: str) -> Suite:
    discover()
    if name not in _SUITES:
        raise UnknownNameError(f"{name!r} is not a suite; available: {', '.join(_SUITES)}")
    return _SUITES[name]


def get_oracle(name: str) -> Oracle:
    """A fresh instance of the oracle ``name``.

    Raises:
        UnknownNameError: unknown or unavailable (missing dependency) oracle.
    """
    discover()
    cls = _ORACLES.get(name)
    if cls is None:
        raise UnknownNameError(f"{name!r} is not an oracle; available: {', '.join(_ORACLES)}")
    missing = [r for r in cls.requires if importlib.util.find_spec(r) is None]
    if missing:
        raise UnknownNameError(f"oracle {name!r} needs {', '.join(missing)}")
    return cls()


# --- report sections -----------------------------------------------------------------------

ReportSection = Callable[[Any, Any], str]
"""``section(root, table) -> markdown`` (empty string: nothing to say for this folder)."""

_SECTIONS: dict[str, ReportSection] = {}


def register_report_section(name: str) -> Callable[[ReportSection], ReportSection]:
    """Decorator adding a section to every report (e.g. a paper's reproduced claims).

    The section runs on the results table only (no simulation); it is placed after the
    methods table, in registration order.
    """

    def deco(fn: ReportSection) -> ReportSection:
        if name in _SECTIONS and _SECTIONS[name] is not fn:
            raise ValueError(f"report section {name!r} registered twice")
        _SECTIONS[name] = fn
        return fn

    return deco


def report_sections() -> dict[str, ReportSection]:
    discover()
    return dict(_SECTIONS)
