"""Which files decide a method's commands, and one hash of them (for resuming sweeps).

A run is kept as finished on resume only while the hash of its method's source is the one it
was made with (:func:`bench.sweep.run_hashes`). The source is the file that defines the
method's class and, transitively, every file it imports from the project's ``methods``
package or, for a plug-in, from its own folder (a file plug-in's folder; a ``module:Class``
plug-in's top-level package): a method's kernel, its helpers, a constant imported from
another module. Imports are read from the files' syntax (``import x``, ``from x import y``,
relative imports, including those under ``if TYPE_CHECKING``), so nothing is imported to
compute the hash. Files elsewhere (the harness in ``bench``, the scenarios, third-party
libraries) are not part of it: a change there is a change of the benchmark, not of a method.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from pathlib import Path

from bench.integrity import sha256_file

PROJECT_ROOT = Path(__file__).resolve().parent.parent
"""The folder holding the project's packages."""
METHODS_PACKAGE = "methods"
"""The project package whose files count as method source for every method."""

Root = tuple[Path, frozenset[str] | None]
"""A folder and the top-level names importable from it (None: any name)."""


def _module_file(name: str, roots: tuple[Root, ...]) -> tuple[Path, Path, str] | None:
    """``(file, its root folder, its package)`` of the dotted module ``name`` (the package
    resolves the file's relative imports), or None when it is not a module under one of
    ``roots``."""
    parts = name.split(".")
    if not all(p.isidentifier() for p in parts):
        return None
    for root, tops in roots:
        if tops is not None and parts[0] not in tops:
            continue
        base = root.joinpath(*parts)
        if (base / "__init__.py").is_file():
            return base / "__init__.py", root, name
        if base.with_suffix(".py").is_file():
            return base.with_suffix(".py"), root, name.rpartition(".")[0]
    return None


def _imported_names(path: Path, package: str) -> frozenset[str]:
    """Dotted names the file imports (``from a import b`` gives ``a`` and ``a.b``: b may be
    a submodule); ``package`` resolves relative imports. An unreadable or unparsable file
    imports nothing (its own bytes are still hashed)."""
    try:
        st = path.stat()
    except OSError:
        return frozenset()
    return _parsed_imports(path, package, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=1024)
def _parsed_imports(path: Path, package: str, mtime_ns: int, size: int) -> frozenset[str]:
    """:func:`_imported_names` of one version of a file (cached by its time and size: a
    sweep hashes the sources of all its methods, which share most files)."""
    try:
        tree = ast.parse(path.read_bytes(), filename=str(path))
    except (OSError, SyntaxError, ValueError):
        return frozenset()
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".") if package else []
                keep = len(parts) - (node.level - 1)
                if keep <= 0:
                    continue
                base = ".".join(parts[:keep] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if base:
                out.add(base)
                out.update(f"{base}.{alias.name}" for alias in node.names if alias.name != "*")
    return frozenset(out)


def source_files(class_file: Path, module: str | None = None) -> list[tuple[str, Path]]:
    """``(name relative to its root, file)`` of the method's source, the class's file first
    and the others sorted.

    Args:
        class_file: the file defining the method's class.
        module: the class's dotted module name (None for a file plug-in: its folder is then
            a root from which any top-level name may be imported).
    """
    class_file = class_file.resolve()
    roots: list[Root] = [(PROJECT_ROOT, frozenset({METHODS_PACKAGE}))]
    if module is None:
        roots.append((class_file.parent, None))
        first = (class_file, class_file.parent, "")
    else:
        is_package = class_file.name == "__init__.py"
        depth = module.count(".") + (2 if is_package else 1)
        root = class_file.parents[depth - 1]
        if not class_file.is_relative_to(PROJECT_ROOT / METHODS_PACKAGE):
            roots.append((root, frozenset({module.partition(".")[0]})))
        first = (class_file, root, module if is_package else module.rpartition(".")[0])
    where = tuple(roots)
    found: dict[Path, str] = {}
    todo = [first]
    while todo:
        path, root, package = todo.pop()
        if path in found:
            continue
        found[path] = path.relative_to(root).as_posix()
        for name in sorted(_imported_names(path, package)):
            hit = _module_file(name, where)
            if hit is not None and hit[0] not in found:
                todo.append(hit)
    first_name = found.pop(class_file)
    rest = sorted(((name, path) for path, name in found.items()), key=lambda item: item[0])
    return [(first_name, class_file), *rest]


def source_hash(files: list[tuple[str, Path]]) -> str:
    """SHA-256 (16 hex digits) of the files' names (relative, so the same in any clone) and
    bytes; "" when one cannot be read."""
    h = hashlib.sha256()
    try:
        for name, path in files:
            h.update(f"{name}\0{sha256_file(path)}\n".encode())
    except OSError:
        return ""
    return h.hexdigest()[:16]
