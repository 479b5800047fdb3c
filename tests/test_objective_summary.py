"""The trace's ``obj/<name>`` columns: the runner's ObjectiveSummary gives exactly the
direct summary (value of a one-row objective, norm of a vector one), keys and order
included, on the builder's Stacks (read from the values' buffer) and on any other Stack."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench import perf
from bench.contract import GATHER_KEY, Stack
from bench.runner import ObjectiveSummary, _objective_summary, current_action
from bench.testing import paper_like_specs, random_stack


def _direct(stack: Stack) -> list[tuple[str, float]]:
    return [(f"obj/{k}", v) for k, v in _objective_summary(stack).items()]


def _assert_exact(got: dict[str, float], want: list[tuple[str, float]]) -> None:
    assert list(got) == [k for k, _ in want]
    for (k, w), g in zip(want, got.values(), strict=True):
        assert g == w or (math.isnan(g) and math.isnan(w)), k


def test_builder_stacks_read_the_buffer_and_match_the_direct_summary() -> None:
    ep = perf._episode()
    summary = ObjectiveSummary()
    v_held = np.zeros(ep.n_vehicle)
    for k in range(120):
        vt = ep.is_vehicle_tick()
        stack = ep.build_stack(v_held)
        assert GATHER_KEY in stack.__dict__
        _assert_exact(summary(stack), _direct(stack))
        assert summary._plan is not None  # accepted on the first tick, kept after
        if vt:
            v_held = 0.01 * np.ones(ep.n_vehicle)
        ep.step(np.full(7, 0.05 * math.sin(k / 10)), v_held if vt else None)


def test_a_vector_objective_is_its_norm() -> None:
    stack = perf._episode().build_stack(np.zeros(4))
    got = ObjectiveSummary()(stack)
    ee = next(o for o in stack.objectives() if o.name == "ee_position")
    assert got["obj/ee_position"] == math.sqrt(float(ee.value @ ee.value))
    assert got["obj/ee_position"] == pytest.approx(float(np.linalg.norm(ee.value)), rel=1e-15)


def test_other_stacks_take_the_direct_path() -> None:
    summary = ObjectiveSummary()
    for seed in range(5):
        stack = random_stack(np.random.default_rng(seed), paper_like_specs())
        _assert_exact(summary(stack), _direct(stack))
        assert summary._plan is None
    built = perf._episode().build_stack(np.zeros(4))
    summary(built)
    assert summary._plan is not None
    other = current_action(built)  # a new Stack: no gather entry
    _assert_exact(summary(other), _direct(other))


def test_a_value_outside_the_buffer_keeps_the_direct_path() -> None:
    stack = perf._episode().build_stack(np.zeros(4))
    obj = stack.levels[-1].objectives[0]
    obj.__dict__["value"] = obj.value.copy()  # no longer a view of the builder's buffer
    summary = ObjectiveSummary()
    _assert_exact(summary(stack), _direct(stack))
    assert summary._plan is None


def test_a_nan_is_reported_and_not_trusted_for_offsets() -> None:
    stack = perf._episode().build_stack(np.zeros(4))
    stack.__dict__[GATHER_KEY][0][0] = math.nan  # the first value, through the buffer
    summary = ObjectiveSummary()
    got = summary(stack)
    _assert_exact(got, _direct(stack))
    assert math.isnan(next(iter(got.values())))
    assert summary._plan is None
