"""Apply nested overrides to frozen dataclasses, with errors that name the valid keys.

Overrides are mappings from dotted keys to values, e.g.
``{"current.enabled": True, "vision_rate": 2.0}`` or nested mappings
``{"current": {"enabled": True}}``. Unknown keys raise :class:`OverrideError` listing the
valid ones; values are converted to the type of the field they replace (tuples from lists,
floats from ints) so TOML and command-line values can be used directly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


class OverrideError(ValueError):
    """An override key that the target does not have, or a value of the wrong type."""


def flatten(overrides: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}`` (dotted keys pass through)."""
    out: dict[str, Any] = {}
    for k, v in overrides.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _convert(old: Any, new: Any, key: str) -> Any:
    if isinstance(old, bool):
        if not isinstance(new, bool):
            raise OverrideError(f"{key}: expected true/false, got {new!r}")
        return new
    if isinstance(old, float) and isinstance(new, int | float) and not isinstance(new, bool):
        return float(new)
    if isinstance(old, int) and isinstance(new, int) and not isinstance(new, bool):
        return new
    if isinstance(old, tuple) and isinstance(new, list | tuple):
        if old and len(new) != len(old) and all(isinstance(x, int | float) for x in old):
            raise OverrideError(f"{key}: expected {len(old)} numbers, got {len(new)}")
        return tuple(float(x) if isinstance(x, int | float) else x for x in new)
    if isinstance(old, str) and not isinstance(new, str):
        raise OverrideError(f"{key}: expected a string, got {new!r}")
    if isinstance(old, int | float) and not isinstance(new, int | float):
        raise OverrideError(f"{key}: expected a number, got {new!r}")
    return new


def apply_overrides(obj: T, overrides: Mapping[str, Any], where: str = "") -> T:
    """Return a copy of dataclass ``obj`` with ``overrides`` applied (nested allowed)."""
    flat = flatten(overrides)
    if not flat:
        return obj
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise OverrideError(f"{where or 'target'} takes no settings; got {sorted(flat)}")
    fields = {f.name: f for f in dataclasses.fields(obj)}
    groups: dict[str, dict[str, Any]] = {}
    direct: dict[str, Any] = {}
    for key, value in flat.items():
        head, _, rest = key.partition(".")
        if head not in fields:
            full = f"{where}.{head}" if where else head
            raise OverrideError(
                f"unknown setting {full!r}; valid settings{' of ' + where if where else ''}: "
                + ", ".join(sorted(fields))
            )
        if rest:
            groups.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    changes: dict[str, Any] = {}
    for head, value in direct.items():
        old = getattr(obj, head)
        sub = f"{where}.{head}" if where else head
        if dataclasses.is_dataclass(old) and isinstance(value, Mapping):
            changes[head] = apply_overrides(old, value, sub)
        else:
            changes[head] = _convert(old, value, sub)
    for head, sub_over in groups.items():
        sub = f"{where}.{head}" if where else head
        base = changes.get(head, getattr(obj, head))
        changes[head] = apply_overrides(base, sub_over, sub)
    try:
        return dataclasses.replace(obj, **changes)
    except (TypeError, ValueError) as exc:
        raise OverrideError(f"{where or 'settings'}: {exc}") from exc


def to_plain(obj: Any) -> Any:
    """Dataclasses, tuples and numpy scalars to JSON-friendly Python values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_plain(x) for x in obj]
    if hasattr(obj, "tolist"):
        return obj.tolist()
    return obj
