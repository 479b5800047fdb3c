"""Registry: re-registration of a re-executed class definition, genuine name clashes."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from bench import registry
from bench.contract import Method
from bench.registry import load_method, register_method

PLUGIN = textwrap.dedent(
    """
    import numpy as np

    from bench.contract import Command, Method
    from bench.registry import register_method


    @register_method("{name}", family="test", description="self-registering plugin")
    class SelfRegistering(Method):
        def solve(self, stack):
            return Command(qdot=np.zeros(stack.n_arm), v=np.zeros(stack.n_vehicle))
    """
)


@pytest.fixture
def clean_names():
    """Registry names used by a test, removed afterwards."""
    names: list[str] = []
    yield names
    for n in names:
        registry._REGISTRY.pop(n, None)
        registry._SOURCES.pop(n, None)


def _write(tmp_path: Path, filename: str, name: str) -> Path:
    path = tmp_path / filename
    path.write_text(PLUGIN.format(name=name))
    return path


def test_loading_a_self_registering_file_twice_replaces_the_class(tmp_path, clean_names):
    clean_names.append("test_registry.self")
    spec = f"{_write(tmp_path, 'plugin.py', 'test_registry.self')}:SelfRegistering"
    first = load_method(spec)
    second = load_method(spec)  # the file runs again: a new class object, same definition
    assert first is not second
    assert registry._REGISTRY["test_registry.self"] is second
    assert second.name == "test_registry.self"


def test_the_same_name_from_another_file_is_still_an_error(tmp_path, clean_names):
    clean_names.append("test_registry.clash")
    load_method(f"{_write(tmp_path, 'a.py', 'test_registry.clash')}:SelfRegistering")
    with pytest.raises(Exception, match="registered twice"):
        load_method(f"{_write(tmp_path, 'b.py', 'test_registry.clash')}:SelfRegistering")


def test_another_class_of_the_same_file_under_the_name_is_an_error(clean_names):
    clean_names.append("test_registry.local")

    @register_method("test_registry.local", family="test", description="first")
    class First(Method):
        pass

    with pytest.raises(ValueError, match="registered twice"):

        @register_method("test_registry.local", family="test", description="second")
        class Second(Method):
            pass

    assert registry._REGISTRY["test_registry.local"] is First
