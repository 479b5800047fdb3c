"""Nested overrides of frozen dataclasses name the valid keys on error."""

from dataclasses import dataclass, field

import pytest

from bench.overrides import OverrideError, apply_overrides, flatten


@dataclass(frozen=True)
class Inner:
    enabled: bool = False
    sigma: float = 0.1


@dataclass(frozen=True)
class Outer:
    rate: float = 2.0
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inner: Inner = field(default_factory=Inner)


def test_dotted_and_nested_keys_apply():
    o = apply_overrides(Outer(), {"inner.enabled": True, "inner": {"sigma": 1}, "rate": 5})
    assert o.inner.enabled and o.inner.sigma == 1.0 and o.rate == 5.0
    assert isinstance(o.rate, float)


def test_unknown_key_lists_valid_ones():
    with pytest.raises(OverrideError, match="inner, rate, start"):
        apply_overrides(Outer(), {"speed": 1})
    with pytest.raises(OverrideError, match="enabled, sigma"):
        apply_overrides(Outer(), {"inner.foo": 1})


def test_wrong_types_are_rejected():
    with pytest.raises(OverrideError, match="true/false"):
        apply_overrides(Outer(), {"inner.enabled": 1})
    with pytest.raises(OverrideError, match="3 numbers"):
        apply_overrides(Outer(), {"start": [1, 2]})
    assert apply_overrides(Outer(), {"start": [1, 2, 3]}).start == (1.0, 2.0, 3.0)


def test_flatten():
    assert flatten({"a": {"b": 1, "c": {"d": 2}}, "e": 3}) == {"a.b": 1, "a.c.d": 2, "e": 3}
