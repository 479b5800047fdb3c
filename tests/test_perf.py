"""perf's cost curves: the synthetic stacks have the requested structure, the curves and
their exponents come out for every method asked (timings themselves are never asserted)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from bench.perf_cost import (
    COST_COLUMNS,
    COST_LEVELS,
    COST_MIN_REPEATS,
    cost_curves,
    format_cost_table,
    scaled_specs,
)
from bench.testing import random_stack


@pytest.mark.parametrize(("levels", "n_arm"), [(5, 7), (40, 7), (10, 36)])
def test_scaled_stacks_have_the_papers_structure(levels, n_arm):
    st = random_stack(np.random.default_rng(0), scaled_specs(levels, n_arm), n_arm=n_arm)
    assert len(st.levels) == levels and st.n == n_arm + 4
    assert st.levels[0].m == 2 * n_arm and all(o.is_inequality for o in st.levels[0].objectives)
    assert [lv.m for lv in st.levels[-3:]] == [3, 3, 4]


def test_too_few_levels_is_refused():
    with pytest.raises(ValueError, match="levels must be >= 4"):
        scaled_specs(3, 7)


def test_cost_curves_give_a_time_per_size_and_an_exponent():
    cc = cost_curves(["simetti"], repeats=3)
    r = cc["methods"]["simetti"]
    assert len(r["levels_us"]) == len(COST_LEVELS) and len(r["columns_us"]) == len(COST_COLUMNS)
    assert all(t > 0 for t in r["levels_us"] + r["columns_us"])
    assert math.isfinite(r["levels_exponent"]) and math.isfinite(r["columns_exponent"])
    assert "simetti" in format_cost_table(cc)
    # simetti's solve is far under the budget: every point takes the repeats asked
    assert r["levels_repeats"] + r["columns_repeats"] == [3] * 7


def test_a_slow_method_has_its_repeats_cut_to_the_budget(monkeypatch):
    import bench.perf_cost as perf_cost

    monkeypatch.setattr(perf_cost, "COST_BUDGET_S", 1e-3)  # 1 ms: tens of simetti solves
    r = cost_curves(["simetti"], repeats=500)["methods"]["simetti"]
    assert all(COST_MIN_REPEATS <= k < 500 for k in r["levels_repeats"]), r["levels_repeats"]


def test_a_first_call_over_the_budget_is_the_point_itself(monkeypatch):
    import bench.perf_cost as perf_cost

    monkeypatch.setattr(perf_cost, "COST_BUDGET_S", 1e-9)  # every solve is over budget
    cc = cost_curves(["simetti"], repeats=50)
    r = cc["methods"]["simetti"]
    assert r["levels_repeats"] == [1] * len(COST_LEVELS)
    assert all(t > 0 for t in r["levels_us"]) and cc["budget_s"] == 1e-9


def test_the_report_shows_the_cost_table_with_failed_points_as_dashes(tmp_path):
    import json

    from bench.report import cost_section

    cc = cost_curves(["simetti"], repeats=3)
    assert cc["methods"]["simetti"]["levels_reasons"] == ["", "", "", ""]
    cc["methods"]["simetti"]["levels_us"][2] = float("nan")  # a failed point
    cc["methods"]["simetti"]["levels_reasons"][2] = "simetti: numerical failure (level 3)"
    (tmp_path / "perf.json").write_text(json.dumps({"cost": cc}))
    text = cost_section(tmp_path)
    assert text.startswith("## Cost growth")
    row = next(line for line in text.splitlines() if line.startswith("| simetti |"))
    assert row.split("|")[4].strip() == "-"  # the 20-level column
    assert "- `simetti` at 20 levels: simetti: numerical failure (level 3)" in text
    assert (tmp_path / "figures" / "cost_curves.png").stat().st_size > 0


@pytest.fixture
def register(monkeypatch):
    """``register(name)``: a class decorator registering a test method, undone after."""
    from bench import registry

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_SOURCES", dict(registry._SOURCES))
    return lambda name: registry.register_method(name, family="test", description=name)


def test_a_failed_cost_point_records_the_solve_reason_and_old_records_say_it_is_missing(
    register,
):
    from bench.contract import Command, Method
    from bench.perf import default_stack
    from bench.perf_cost import _cost_point, cost_failures

    @register("test_cost_fails")
    class Fails(Method):
        def solve(self, stack):
            return Command.failure(stack, "no answer\n  on purpose")

    t, reps, why = _cost_point(default_stack(), "test_cost_fails", 3)
    assert math.isnan(t) and reps >= 1 and why == "no answer on purpose"
    old = {
        "levels": [5, 10],
        "columns": [11],
        "methods": {"m": {"levels_us": [1.0, float("nan")], "columns_us": [2.0]}},
    }
    assert cost_failures(old) == [("m", "10 levels", "reason not recorded")]


def test_a_method_that_raises_is_a_failed_row_with_its_reason_and_the_others_are_timed(
    register,
):
    from bench.contract import Command, Method
    from bench.perf import default_stack, format_table, time_methods
    from bench.perf_cost import _cost_point

    @register("test_perf_raises")
    class Raises(Method):
        calls = 0

        def solve(self, stack):
            Raises.calls += 1
            if Raises.calls > 3:  # after setup and warm-up: inside the timed blocks
                raise RuntimeError("broken\nplug-in")
            return Command.from_y(np.zeros(stack.n), stack.n_arm)

    rows = time_methods(default_stack(), ["test_perf_raises", "simetti"], 40, warmup=2, block=5)
    by = {r["name"]: r for r in rows}
    assert by["simetti"]["ok"] and math.isfinite(by["simetti"]["median_us"])
    bad = by["test_perf_raises"]
    assert not bad["ok"] and math.isnan(bad["median_us"])
    assert bad["reason"] == "raised RuntimeError: broken plug-in"
    assert "failed: test_perf_raises: raised RuntimeError: broken plug-in" in format_table(rows)
    t, reps, why = _cost_point(default_stack(), "test_perf_raises", 3)
    assert math.isnan(t) and reps == 0 and why.startswith("raised RuntimeError")


def test_a_methods_cost_points_are_timed_in_interleaved_rounds(register):
    """Each point's calls are spread over COST_ROUNDS rounds (a slow phase of the host falls
    on every size alike); a point that raises mid-way fails alone, the others finish."""
    from bench.contract import Command, Method
    from bench.perf_cost import COST_ROUNDS, _cost_points
    from bench.testing import paper_like_specs, random_stack

    order: list[int] = []

    @register("test_cost_rounds")
    class Logs(Method):
        def solve(self, stack):
            order.append(stack.n_arm)
            if stack.n_arm == 9 and order.count(9) > 12:
                raise RuntimeError("gave up")
            return Command.from_y(np.zeros(stack.n), stack.n_arm)

    rng = np.random.default_rng(0)
    stacks = [random_stack(rng, paper_like_specs(), n_arm=n) for n in (7, 8, 9)]
    points = _cost_points(stacks, "test_cost_rounds", 40)
    timed = order[6:]  # after each point's two sizing calls
    assert [n for n, _ in itertools.groupby(timed)][:6] == [7, 8, 9, 7, 8, 9]
    assert timed.count(7) == timed.count(8) == 40
    assert max(len(list(g)) for _, g in itertools.groupby(timed)) == 40 // COST_ROUNDS
    (t7, k7, why7), (_, _, why8), (t9, k9, why9) = points
    assert t7 > 0 and k7 == 40 and why7 == why8 == ""
    assert math.isnan(t9) and k9 == 0 and why9 == "raised RuntimeError: gave up"


def test_the_table_says_when_it_has_no_reference_and_no_previous_figures():
    from bench.perf import format_table

    row = {
        "name": 'weighted_qp[solver="proxsuite"]',
        "median_us": 1000.0,
        "p99_us": 2000.0,
        "ratio_to_reference": float("nan"),
        "ok": True,
        "calibration_us": 30.0,
    }
    text = format_table([row])
    assert "(no ratios: the reference method simetti is not in this run)" in text
    if (Path(__file__).resolve().parents[1] / "results" / "perf.json").exists():
        assert text.endswith("none of these methods is in the committed perf.json")
        both = format_table([row, {**row, "name": "simetti", "ratio_to_reference": 1.0}])
        assert "no ratios" not in both and "previous committed medians [us]: simetti " in both
