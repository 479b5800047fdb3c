"""The files that make a method's source hash (bench.source_hash): what a method imports
from the methods package or its plug-in's folder, transitively, and nothing else."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from bench import registry
from bench.source_hash import PROJECT_ROOT, source_files, source_hash
from bench.sweep import method_source_hash


def _names(method: str) -> list[str]:
    cls = registry.resolve_method(method).cls()
    path = Path(sys.modules[cls.__module__].__file__ or "")
    return [name for name, _ in source_files(path, cls.__module__)]


def test_a_built_in_method_covers_its_kernel_and_the_constants_it_imports():
    names = _names("icat")
    assert names[0] == "methods/icat/method.py"
    # the kernel (a compiled function imported by name), a module whose only import is a
    # constant (SINGULAR_EPSILON), and a helper of another method package
    assert {"methods/icat/kernel.py", "methods/icat/regpinv.py"} <= set(names)
    assert "methods/activation/arrays.py" in names
    assert all(n.startswith("methods/") for n in names)  # not bench, scenarios or libraries
    assert "methods/activation/kernels.py" in _names("simetti")
    assert "methods/hqp/certify_kernels.py" in _names("hqp_daqp")  # bound as a module


def test_a_variant_has_its_base_methods_sources():
    assert _names("simetti.paper") == _names("simetti")
    spec = registry.resolve_method
    assert method_source_hash(spec("simetti.paper")) == method_source_hash(spec("simetti"))


def _plugin(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "gains.py").write_text("from helpers_deep import K\nGAIN = K\n")
    (folder / "helpers_deep.py").write_text("K = 0.5\n")
    (folder / "other.py").write_text("NOT_IMPORTED = True\n")
    main = folder / "plug.py"
    main.write_text(
        "import numpy as np\nfrom gains import GAIN\nfrom bench.contract import Method\n"
    )
    return main


def test_a_file_plugin_covers_its_folder_transitively_and_nowhere_else(tmp_path):
    main = _plugin(tmp_path / "a")
    files = source_files(main)
    assert [n for n, _ in files] == ["plug.py", "gains.py", "helpers_deep.py"]
    before = source_hash(files)
    (tmp_path / "a" / "other.py").write_text("NOT_IMPORTED = False\n")
    assert source_hash(source_files(main)) == before
    (tmp_path / "a" / "helpers_deep.py").write_text("K = 0.25\n")  # two imports away
    assert source_hash(source_files(main)) != before


def test_the_hash_is_the_same_in_another_folder(tmp_path):
    a = _plugin(tmp_path / "a")
    shutil.copytree(tmp_path / "a", tmp_path / "elsewhere" / "b")
    b = tmp_path / "elsewhere" / "b" / "plug.py"
    assert source_hash(source_files(a)) == source_hash(source_files(b))


def test_a_package_plugin_follows_relative_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "mypkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "law.py").write_text("from ..tables import T\nfrom . import extra\n")
    (pkg / "tables.py").write_text("T = 1\n")
    (pkg / "sub" / "extra.py").write_text("E = 2\n")
    names = [n for n, _ in source_files(pkg / "sub" / "law.py", "mypkg.sub.law")]
    assert names[0] == "mypkg/sub/law.py"
    assert {"mypkg/tables.py", "mypkg/sub/extra.py", "mypkg/sub/__init__.py"} <= set(names)


def test_an_unparsable_helper_is_hashed_by_its_bytes(tmp_path):
    main = _plugin(tmp_path / "a")
    (tmp_path / "a" / "gains.py").write_text("def broken(:\n")
    files = source_files(main)
    assert [n for n, _ in files] == ["plug.py", "gains.py"]
    before = source_hash(files)
    assert len(before) == 16
    (tmp_path / "a" / "gains.py").write_text("def broken(:  \n")
    assert source_hash(source_files(main)) != before


def test_an_unreadable_file_gives_no_hash(tmp_path):
    main = _plugin(tmp_path / "a")
    files = source_files(main)
    (tmp_path / "a" / "gains.py").unlink()
    assert source_hash(files) == ""


@pytest.mark.parametrize("method", ["simetti", "icat", "hqp_daqp", "pink"])
def test_every_source_file_is_in_the_project(method):
    cls = registry.resolve_method(method).cls()
    path = Path(sys.modules[cls.__module__].__file__ or "")
    for _, f in source_files(path, cls.__module__):
        assert f.is_relative_to(PROJECT_ROOT / "methods")
