"""The cached level layout (methods.activation.arrays.LayoutCache) changes no command.

The builder's gather entry (bench.contract.GATHER_KEY) is checked against the concatenation.
Every test compares a method using the cache with the same method on the former path
(``flatten_levels`` on every call): qdot and v must be bit-identical
(``np.array_equal``), on the paper Stack, along a closed-loop run, on Stacks whose arrays
are not views of one buffer, and when the structure changes between calls (an action's
levels removed).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from bench import perf, registry
from bench.contract import GATHER_KEY, Command, Level, Stack
from bench.runner import current_action
from bench.testing import paper_like_specs, random_stack
from methods.activation.arrays import FlatLevels, LayoutCache, flatten_levels, gather_source

METHODS = ("simetti", "simetti_dp", "icat", "set_based", "sns", "idv")


def _pair(name: str) -> tuple[Any, Any]:
    """(method with the cache, the same method on the former path)."""
    fast = registry.resolve_method(name).make()
    former = registry.resolve_method(name).make()
    if name == "simetti_dp":
        former._flat_arm = former._flat_vehicle = _former_flatten
    elif name == "icat":
        former._layouts = _NoLayouts()
    else:
        former._flat = _former_flatten
    return fast, former


def _former_flatten(levels: tuple[Level, ...], source: Any = None) -> FlatLevels:
    return flatten_levels(levels)


class _NoLayouts(dict):  # type: ignore[type-arg]
    """icat's layout caches, replaced by the former path (a fresh flatten every call)."""

    def get(self, key: Any, default: Any = None) -> Any:
        return lambda levels, source=None: flatten_levels(levels)


def _assert_same(a: Command, b: Command) -> None:
    assert np.array_equal(a.qdot, b.qdot)
    assert np.array_equal(a.v, b.v)
    assert (a.ok, a.reason) == (b.ok, b.reason)
    assert dict(a.diagnostics) == dict(b.diagnostics)


def _assert_flat_equal(a: FlatLevels, b: FlatLevels) -> None:
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape
            assert np.array_equal(x, y)
            assert np.array_equal(np.signbit(x), np.signbit(y))
        else:
            assert x == y


def _map_levels(stack: Stack, fn: Callable[[tuple[Level, ...]], tuple[Level, ...]]) -> Stack:
    """``stack`` with every ordering passed through ``fn``."""
    fields = {f: getattr(stack, f) for f in perf._STACK_FIELDS}
    for f in ("levels", "arm_levels", "vehicle_levels"):
        if fields[f] is not None:
            fields[f] = fn(fields[f])
    return Stack(**fields)


def _copied(levels: tuple[Level, ...]) -> tuple[Level, ...]:
    """The same levels with every value and Jacobian a separate array (no shared base)."""
    return tuple(
        Level(
            lv.name,
            tuple(
                dataclasses.replace(o, value=o.value.copy(), jacobian=o.jacobian.copy())
                for o in lv.objectives
            ),
        )
        for lv in levels
    )


def _assert_gather_exact(stack: Stack) -> None:
    """The builder's gather entry picks out exactly every ordering's concatenated rows."""
    vbuf, jbuf, orderings = stack.__dict__[GATHER_KEY]
    for attr, (_, vidx, jidx) in orderings.items():
        flat = flatten_levels(getattr(stack, attr))
        assert np.array_equal(vbuf[vidx], flat.value)
        assert np.array_equal(jbuf[jidx], flat.jacobian)
        assert vbuf[vidx].flags.c_contiguous and jbuf[jidx].flags.c_contiguous


def test_flat_equals_flatten_levels_on_paper_stack() -> None:
    stack = perf.paper_stack()
    cache = LayoutCache()
    for levels in (stack.levels, stack.levels, stack.arm_levels, stack.levels):
        assert levels is not None
        _assert_flat_equal(cache(levels), flatten_levels(levels))
    for attr in ("levels", "levels", "arm_levels", "levels", "levels"):
        levels = getattr(stack, attr)
        _assert_flat_equal(cache(levels, gather_source(stack, attr)), flatten_levels(levels))
    assert cache._token is not None


@pytest.mark.parametrize("name", METHODS)
def test_paper_stack_bit_identical(name: str) -> None:
    fast, former = _pair(name)
    for vt in (True, False):
        stack = perf.paper_stack(vehicle_tick=vt)
        for _ in range(3):
            _assert_same(fast.solve(stack), former.solve(stack))


@pytest.mark.parametrize("name", METHODS)
def test_closed_loop_bit_identical(name: str) -> None:
    fast, former = _pair(name)
    ep = perf._episode()
    v_held = np.zeros(ep.n_vehicle)
    layout = None
    for k in range(150):
        vt = ep.is_vehicle_tick()
        stack = ep.build_stack(v_held)
        cmd = fast.solve(stack)
        _assert_same(cmd, former.solve(stack))
        if name == "icat":
            (cache,) = fast._layouts.values()
        else:
            cache = fast._flat_arm if name == "simetti_dp" else fast._flat
        if k == 0:
            layout = cache._layout
        assert cache._layout is layout  # the builder's ticks hit the cached layout
        assert cache._token is not None  # and read the builder's buffers
        _assert_gather_exact(stack)
        if vt:
            v_held = cmd.v
        ep.step(cmd.qdot, cmd.v if vt else None)


@pytest.mark.parametrize("name", METHODS)
def test_arrays_not_views_of_one_buffer(name: str) -> None:
    fast, former = _pair(name)
    stack = perf.paper_stack()
    copied = _map_levels(stack, _copied)
    first = copied.levels[0].objectives[0]
    assert first.value.base is None and first.jacobian.base is None
    for st in (stack, copied, copied, stack, copied):
        _assert_same(fast.solve(st), former.solve(st))


@pytest.mark.parametrize("name", METHODS)
def test_random_stacks_not_views(name: str) -> None:
    fast, former = _pair(name)
    for seed in range(6):
        st = random_stack(np.random.default_rng(seed), paper_like_specs())
        _assert_same(fast.solve(st), former.solve(st))
        _assert_same(fast.solve(st), former.solve(st))


@pytest.mark.parametrize("name", METHODS)
def test_structure_changes_between_calls(name: str) -> None:
    """A transitions-scenario Stack and its current action's (levels removed), alternately;
    then a bound changed, a level dropped, and a signed zero, each against the former path."""
    fast, former = _pair(name)
    ep = registry.get_scenario("transitions").resolve(0).open(0)
    v_held = np.zeros(ep.n_vehicle)
    for _ in range(5):
        full = ep.build_stack(v_held)
        cur = current_action(full)
        assert len(cur.levels) < len(full.levels)
        for st in (full, cur, full, cur, cur):
            _assert_same(fast.solve(st), former.solve(st))
        cmd = fast.solve(cur)
        ep.step(cmd.qdot, cmd.v if ep.is_vehicle_tick() else None)
    stack = perf.paper_stack()

    def moved(levels: tuple[Level, ...]) -> tuple[Level, ...]:
        lv = levels[0]
        o0 = dataclasses.replace(lv.objectives[0], bound=lv.objectives[0].bound + 0.1)
        return (Level(lv.name, (o0, *lv.objectives[1:])), *levels[1:])

    def signed_zero(levels: tuple[Level, ...]) -> tuple[Level, ...]:
        return tuple(
            Level(
                lv.name,
                tuple(
                    dataclasses.replace(o, bound=-0.0) if o.bound == 0.0 else o
                    for o in lv.objectives
                ),
            )
            for lv in levels
        )

    variants = [
        stack,
        _map_levels(stack, moved),
        _map_levels(stack, lambda lv: lv[1:]),
        _map_levels(stack, signed_zero),
        stack,
    ]
    for st in variants:
        _assert_same(fast.solve(st), former.solve(st))
    cache = LayoutCache()
    for st in variants:
        _assert_flat_equal(cache(st.levels), flatten_levels(st.levels))
