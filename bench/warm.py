"""Compile the methods' numba kernels into numba's on-disk cache: ``python -m bench warm``.

On a fresh clone numba's cache is empty, and the first solve of a kernel-backed method
compiles its kernel (on the 2-core reference host, in one process: set_based about 36 s,
icat 18 s, simetti 19 s, idv 13 s, hqp_daqp 7 s and the exact methods' certificate 76 s,
simetti_dp 5 s, the objective kernel 13 s).
Every process that starts before a kernel is in the cache compiles it again: two test workers
or two sweep workers each pay for every kernel they use. This command compiles each kernel once, in
``--workers`` processes, after which every process loads them from the cache (about 0.3 s each).
``make test`` runs it before the tests.

Methods with the same kernel modules are compiled in one process (they share compiled helper
functions), the groups with the most kernels first and the objective kernel last, each
process taking the next group when it is done. Each method solves a synthetic paper-sized Stack
(:func:`bench.perf.default_stack`, the same array types as a run's); the objective kernel
compiles by building the perf scenario's Stack. A method that fails to build or solve is
named with its error and the others go on (exit code 1); it costs the later processes
nothing but their own compile.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from types import ModuleType

from bench import registry
from bench.cli import one_line
from bench.options import OneLineParser, option_type
from bench.waiting import completed

#: The work item that compiles the scenarios' objective kernel.
OBJECTIVES = "(objective kernel)"


def _imports(module: ModuleType) -> set[str]:
    """Names of the modules ``module``'s source imports, function-level imports included."""
    try:
        tree = ast.parse(inspect.getsource(module))
    except (OSError, TypeError, SyntaxError):
        return set()
    package = module.__name__ if hasattr(module, "__path__") else module.__package__ or ""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            try:
                base = importlib.util.resolve_name("." * node.level + (node.module or ""), package)
            except (ImportError, ValueError):
                continue
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return found


def _dispatchers(name: str) -> list[object]:
    """The numba dispatchers defined or imported at the top of module ``name``, and those of
    the same package's modules it binds as modules (``from methods.hqp import
    certify_kernels as ck``: the certificate's kernels, most of the exact methods' compile)."""
    from numba.core.registry import CPUDispatcher

    mod = importlib.import_module(name)
    package = name.split(".")[0] + "."
    found: list[object] = []
    for obj in list(vars(mod).values()):
        if isinstance(obj, CPUDispatcher):
            found.append(obj)
        elif isinstance(obj, ModuleType) and obj is not mod and obj.__name__.startswith(package):
            found += [d for d in list(vars(obj).values()) if isinstance(d, CPUDispatcher)]
    return found


_KERNEL_MODULES: dict[type, frozenset[str]] = {}


def _kernel_modules(cls: type) -> frozenset[str]:
    """Modules defining the numba dispatchers that ``cls``'s module uses.

    The dispatchers are looked up in the class's module and in every module its source
    imports, also inside functions (kernels are often imported at the first ``setup``);
    importing a kernel module compiles nothing. Cached per class (variants share it).
    """
    if cls in _KERNEL_MODULES:
        return _KERNEL_MODULES[cls]
    names: set[str] = set()
    for klass in cls.__mro__:  # a subclass runs its base's kernels
        home = sys.modules.get(klass.__module__)
        if home is not None and klass.__module__.split(".")[0] not in ("bench", "builtins"):
            names |= {home.__name__} | _imports(home)
    mods: set[str] = set()
    for name in names:
        if name.split(".")[0] in ("numba", "numpy", "scipy"):
            continue
        try:
            found = _dispatchers(name)
        except Exception:  # a name that is not a module (an imported function) or optional
            continue
        mods.update(d.py_func.__module__ for d in found)  # type: ignore[attr-defined]
    _KERNEL_MODULES[cls] = frozenset(mods)
    return _KERNEL_MODULES[cls]


def kernel_groups(names: Sequence[str]) -> list[tuple[str, ...]]:
    """The methods among ``names`` that use numba kernels, grouped by their kernel modules.

    Methods with the same set of kernel modules (a method and its variants, methods that
    run one family's kernels) form one group; groups with more numba dispatchers come first.
    Methods without numba kernels are left out (nothing to compile).
    """
    groups: dict[frozenset[str], list[str]] = {}
    for name in names:
        mods = _kernel_modules(registry.resolve_method(name).cls())
        if mods:
            groups.setdefault(mods, []).append(name)
    order = sorted(groups.items(), key=lambda kv: (-_size(kv[0]), sorted(kv[0])))
    return [tuple(n) for _, n in order]


def _size(modules: frozenset[str]) -> int:
    """Number of numba dispatchers in ``modules``: the groups' order, a proxy of compile time.

    The largest first, so that the processes finish close together (longest job first).
    """
    return sum(len(_dispatchers(name)) for name in modules)


def _warm(group: tuple[str, ...]) -> tuple[tuple[str, ...], float, list[str]]:
    """Compile one group in this process; returns (group, seconds, failures)."""
    import numpy as np

    from bench.perf import default_stack, paper_stack

    t0 = time.perf_counter()
    failures = []
    if group == (OBJECTIVES,):
        try:
            paper_stack()
        except Exception as exc:  # named; the methods' groups do not need it
            failures.append(f"{OBJECTIVES}: {type(exc).__name__}: {one_line(exc)}")
        return group, time.perf_counter() - t0, failures
    stack = default_stack()
    for name in group:
        try:
            method = registry.resolve_method(name).make()
            method.setup(stack)
            cmd = method.solve(stack)
            if not np.all(np.isfinite(cmd.qdot)):
                raise RuntimeError("non-finite command on the synthetic Stack")
        except Exception as exc:  # named; the other methods go on
            failures.append(f"{name}: {type(exc).__name__}: {one_line(exc)}")
    return group, time.perf_counter() - t0, failures


def _child_init(parent: int) -> None:
    """A compile process dies with its parent and leaves Ctrl-C to it."""
    from bench.executors import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)


def warm(names: Sequence[str] | None = None, workers: int = 2, out=print) -> int:
    """Compile the kernels of ``names`` (default every available method); exit code."""
    from bench.executors import single_thread_env

    single_thread_env()
    registry.discover()
    chosen = list(names) if names else registry.method_names()
    groups = [*kernel_groups(chosen), (OBJECTIVES,)]
    out(
        f"warm: compiling the kernels of {sum(len(g) for g in groups[:-1])} methods in "
        f"{len(groups) - 1} groups and the objective kernel, {workers} process(es)"
    )
    t0 = time.perf_counter()
    failures: list[str] = []
    ctx = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
    pool = ProcessPoolExecutor(
        min(workers, len(groups)), mp_context=ctx, initializer=_child_init, initargs=(os.getpid(),)
    )
    try:
        futures = {pool.submit(_warm, g): g for g in groups}
        for fut in completed(futures):  # wakes: a Ctrl-C to another thread is raised
            try:
                group, secs, fails = fut.result()
            except BrokenProcessPool:  # a killed or crashed process: named, the rest go on
                failures.append(f"{', '.join(futures[fut])}: the compile process died")
                continue
            out(f"  {secs:6.1f} s  {', '.join(group)}")
            failures.extend(fails)
    except BaseException:  # Ctrl-C: no process left compiling behind the prompt
        for child in multiprocessing.active_children():
            child.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    for f in failures:
        out(f"warm: failed: {f}")
    out(f"warm: done in {time.perf_counter() - t0:.1f} s, {len(failures)} failure(s)")
    return 1 if failures else 0


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="python -m bench warm", description=__doc__.split("\n\n")[0])
    p.add_argument("--methods", nargs="+", help="method names or specs (default: every one)")
    p.add_argument(
        "--workers", type=option_type("workers"), default=2, help="processes (2, one a core)"
    )
    args = p.parse_args(argv)
    if args.methods:
        for name in args.methods:
            registry.resolve_method(name)  # unknown names: one line, before anything runs
    return warm(args.methods, args.workers)


if __name__ == "__main__":
    raise SystemExit(main())
