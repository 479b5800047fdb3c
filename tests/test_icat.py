"""iCAT (icat, icat_dp): pseudo-inverse limits, exactness on equality hierarchies, continuity
of W_k and of the output, task transitions in time, saturation, the two-pass coordinator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_simetti import RNG_SPECS, lexicographic_reference

from bench.contract import Level, Objective, Stack
from bench.params import ParamError
from bench.registry import make_method, resolve_method
from bench.testing import LevelSpec, paper_like_specs, random_stack
from methods.icat.dp import IcatDP
from methods.icat.method import Icat
from methods.icat.recursion import (
    ICAT_PARAMS,
    compute_budget,
    saturate,
    solve_recursion_numpy,
    vehicle_level,
)
from methods.icat.regpinv import compute_inverse_gain, icat_pinv, reg_pinv
from methods.icat.terms import TransitionTracker, compute_level_rows

DEFAULTS = {p.name: p.default for p in ICAT_PARAMS}
EXACT = {"singular_damping": 0.0, "saturation": False}  # no regularization, no budget

SPECS = [
    *RNG_SPECS,
    [
        LevelSpec(3, kind="mixed", activation="band", columns="arm"),
        LevelSpec(2, kind="upper", activation="band", columns="vehicle"),
        LevelSpec(3),
        LevelSpec(3, rank=2),
        LevelSpec(4, columns="vehicle"),
    ],
]


def _stack(seed: int, **kw) -> Stack:
    st = random_stack(np.random.default_rng(seed), SPECS[seed % len(SPECS)])
    return dataclasses.replace(st, **kw) if kw else st


# --- the pseudo-inverse -------------------------------------------------------------------


def test_icat_pinv_limit_cases():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((3, 11))
    eye = np.eye(11)
    # A = I, Q = I, no damping: the Moore-Penrose pseudo-inverse
    np.testing.assert_allclose(icat_pinv(x, np.ones(3), eye, 1.0, 0.01, 0.0), np.linalg.pinv(x))
    # A = 0: nothing (the level is out of force)
    assert not icat_pinv(x, np.zeros(3), eye, 1.0, 0.01, 0.01).any()
    # Q an orthogonal projector and X = J Q: eta changes nothing
    basis = np.linalg.qr(rng.standard_normal((11, 6)))[0]
    q = basis @ basis.T
    xq = x @ q
    for eta in (0.1, 1.0, 10.0):
        np.testing.assert_allclose(
            icat_pinv(xq, np.ones(3), q, eta, 0.01, 0.0), np.linalg.pinv(xq), atol=1e-12
        )


def test_both_damping_forms_are_the_inverse_above_the_threshold_and_bounded_below():
    s = np.array([0.0, 1e-4, 0.005, 0.01, 0.02, 1.0])
    for form in ("paper", "rml"):
        g = compute_inverse_gain(s, 0.01, 0.01, form)
        np.testing.assert_allclose(g[-2:], 1.0 / s[-2:])
        assert np.isfinite(g).all() and g.max() <= 1.0 / 0.01 + 1e-12
    # paper: 1 / (s + p), rml (tpik RegPinv): s / (s^2 + p)
    assert compute_inverse_gain(np.array([0.0]), 0.01, 0.04, "paper")[0] == pytest.approx(25.0)
    assert compute_inverse_gain(np.array([0.0]), 0.01, 0.04, "rml")[0] == 0.0


def test_reg_pinv_without_damping_is_the_pseudo_inverse_of_a_singular_matrix():
    b = np.random.default_rng(1).standard_normal((4, 11))
    m = b.T @ b  # rank 4
    np.testing.assert_allclose(reg_pinv(m, 0.01, 0.0), np.linalg.pinv(m), atol=1e-10)


# --- the recursion --------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("scaling", ["spectral", "none"])
def test_equality_hierarchy_equals_the_exact_lexicographic_solution(seed, scaling):
    rng = np.random.default_rng(seed)
    sizes = rng.choice([1, 2, 3], size=int(rng.integers(2, 5)))
    st = random_stack(rng, [LevelSpec(int(m)) for m in sizes])
    ref = lexicographic_reference(st)
    for backend in ("numba", "numpy"):
        for final in (True, False):
            y = Icat(backend=backend, row_scaling=scaling, final_level=final, **EXACT).solve(st).y
            np.testing.assert_allclose(y, ref, atol=1e-9)


@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"pinv_form": "rml"},
        {"pinv_form": "rml", "singular_threshold": 0.01, "singular_damping": 1e-4},
        {"row_scaling": "none", "singular_threshold": 0.01, "singular_damping": 0.01},
        {"eta": 10.0, "max_joint_rate": 0.2, "max_linear_velocity": 0.1},
        {"max_joint_rate": 0.2, "max_linear_velocity": 0.1, "budget_floor": 0.2},
        {"eta": 0.0},
        {"final_level": False, "saturation": False},
    ],
)
def test_numba_kernel_agrees_with_numpy_reference(variant):
    nb, ref = Icat(**variant), Icat(backend="numpy", **variant)
    errors = []
    for seed in range(40):
        st = _stack(seed)
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        errors.append(np.abs(a.y - b.y).max() / (1.0 + np.abs(b.y).max()))
        alphas = {k: v for k, v in b.diagnostics.items() if k.startswith("alpha/")}
        assert {k: a.diagnostics[k] for k in alphas} == pytest.approx(alphas, abs=1e-15)
    # (the saturation counters are not compared: a budget used up exactly is 0 in one back-end
    # and 1e-17 in the other, and tpik's Saturate then freezes or lets pass a later step whose
    # component there is round-off; y agrees all the same)
    assert np.median(errors) < 1e-12 and max(errors) < 1e-9


@pytest.mark.parametrize("arm_velocity", ["measured", "computed"])
@pytest.mark.parametrize("hierarchy", ["unified", "dp"])
def test_icat_dp_numba_agrees_with_numpy_reference(arm_velocity, hierarchy):
    kw = {"arm_velocity": arm_velocity, "hierarchy": hierarchy}
    nb, ref = IcatDP(**kw), IcatDP(backend="numpy", **kw)
    for seed in range(24):
        st = _split_lists(_stack(seed, vehicle_tick=seed % 3 != 0))
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        np.testing.assert_allclose(a.y, b.y, atol=1e-9 * (1.0 + np.abs(b.y).max()))


def test_inactive_levels_change_nothing():
    # a level with A = 0 is skipped (tpik's A.isZero() branch); Q and rho pass through
    rng = np.random.default_rng(2)
    lower = random_stack(rng, [LevelSpec(3), LevelSpec(2)])
    inactive = random_stack(rng, [LevelSpec(3, kind="mixed", activation="inactive")])
    both = dataclasses.replace(lower, levels=(*inactive.levels, *lower.levels))
    for backend in ("numba", "numpy"):
        np.testing.assert_allclose(
            Icat(backend=backend).solve(both).y, Icat(backend=backend).solve(lower).y, atol=1e-14
        )


def test_final_level_is_a_no_op_on_exact_projectors_and_acts_on_partial_ones():
    rng = np.random.default_rng(4)
    eq = random_stack(rng, [LevelSpec(3), LevelSpec(2)])
    with_final = Icat(**EXACT).solve(eq).y
    np.testing.assert_allclose(with_final, Icat(final_level=False, **EXACT).solve(eq).y)
    band = random_stack(rng, [LevelSpec(2, kind="lower", activation="band"), LevelSpec(3)])
    a = Icat(saturation=False).solve(band).y
    b = Icat(saturation=False, final_level=False).solve(band).y
    assert np.abs(a - b).max() > 1e-6  # the paper's last level runs; tpik's does nothing
    assert np.linalg.norm(a) < np.linalg.norm(b)  # it damps the residual motion


# --- continuity ---------------------------------------------------------------------------


def _sweep_stack(value: float) -> Stack:
    """An inequality whose row is close to one row of the 3-row level below it."""
    rng = np.random.default_rng(3)
    base = random_stack(rng, [LevelSpec(3), LevelSpec(6)])
    row = base.levels[0].jacobian[:1] + 0.3 * rng.standard_normal((1, 11))
    ineq = Objective("sweep", "lower", [value], row, bound=0.0, band=0.5, gain=1.0)
    return dataclasses.replace(base, levels=(Level("ineq", (ineq,)), *base.levels))


def _sweep(values: np.ndarray, backend: str = "numpy") -> tuple[np.ndarray, np.ndarray]:
    """Outputs y and W of the level below the swept inequality, along the sweep."""
    p = dict(DEFAULTS, saturation=False)
    ys, ws = [], []
    method = Icat(backend=backend, saturation=False)
    for v in values:
        st = _sweep_stack(v)
        rows, _ = compute_level_rows(st.levels)
        res = solve_recursion_numpy(rows, st.n, p)
        ws.append(res.w[1])
        ys.append(method.solve(st).y)
        np.testing.assert_allclose(ys[-1], res.y, atol=1e-10)
    return np.array(ys), np.array(ws)


def test_w_and_output_change_by_order_of_the_step_as_an_upper_activation_moves():
    steps = {}
    for k in (101, 201):
        values = np.linspace(-0.1, 0.6, k)  # past the bound, through the band, beyond it
        ys, ws = _sweep(values)
        h = values[1] - values[0]
        steps[k] = (np.abs(np.diff(ws, axis=0)).max(), np.abs(np.diff(ys, axis=0)).max(), h)
        assert steps[k][0] / h < 20.0 and steps[k][1] / h < 20.0  # bounded slopes
    (w1, y1, _), (w2, y2, _) = steps[101], steps[201]
    assert w2 < 0.6 * w1 and y2 < 0.6 * y1  # halving the step halves the largest change
    # and W does move materially: the level below gives way as the inequality comes into force
    ys, ws = _sweep(np.linspace(-0.1, 0.6, 71))
    assert (ws.max(axis=0) - ws.min(axis=0)).max() > 0.1


def test_output_is_continuous_in_the_activation_of_a_conflicting_upper_level():
    # the upper inequality and the level below it ask for opposite rates on the same row
    row = np.random.default_rng(5).standard_normal((1, 11))
    below = Objective("task", "equality", [0.5], row, gain=1.0)
    ys = []
    values = np.linspace(-0.1, 0.6, 301)
    for v in values:
        up = Objective("limit", "lower", [v], row, bound=0.0, band=0.5, gain=1.0)
        st = Stack((Level("limit", (up,)), Level("task", (below,))), n_arm=7, n_vehicle=4, dt=0.01)
        ys.append(Icat(saturation=False).solve(st).y)
    jumps = np.abs(np.diff(np.array(ys), axis=0)).max()
    assert jumps / (values[1] - values[0]) < 20.0


# --- task transitions ---------------------------------------------------------------------


def _transition_stacks(flags: list[bool], dt: float = 0.01) -> list[Stack]:
    base = random_stack(np.random.default_rng(6), [LevelSpec(2), LevelSpec(3), LevelSpec(4)])
    names = [lv.objectives[0].name for lv in base.levels]  # L0_eq, L1_eq, L2_eq
    return [
        dataclasses.replace(base, time=k * dt, in_action={names[1]: f}) for k, f in enumerate(flags)
    ]


def test_transition_factor_follows_the_bell_and_the_output_is_continuous_in_time():
    n_on, n_off = 100, 150
    flags = [True] * n_on + [False] * n_off + [True] * 100
    stacks = _transition_stacks(flags)
    method = Icat(transition_time=0.5)
    method.setup(stacks[0])
    cmds = [method.solve(st) for st in stacks]
    ap = np.array([c.diagnostics["a_p/L1_eq"] for c in cmds])
    t = np.array([st.time for st in stacks])
    # leaving at t = 1.0: a_p = 1 - bell((t - 1) / T); entering again at t = 2.5 from 0
    for k in range(len(t)):
        if k < n_on:
            expected = 1.0
        elif k < n_on + n_off:
            x = min((t[k] - t[n_on]) / 0.5, 1.0)
            expected = 1.0 - 0.5 * (1.0 - math.cos(math.pi * x))
        else:
            x = min((t[k] - t[n_on + n_off]) / 0.5, 1.0)
            expected = 0.5 * (1.0 - math.cos(math.pi * x))
        assert ap[k] == pytest.approx(expected, abs=1e-12)
    ys = np.array([c.y for c in cmds])
    smooth = np.abs(np.diff(ys, axis=0)).max()
    # the same action changes with T = 0 jump at the switch
    abrupt = Icat(transition_time=0.0)
    ys0 = np.array([abrupt.solve(st).y for st in stacks])
    jump = np.abs(np.diff(ys0, axis=0)).max()
    assert jump > 8 * smooth
    # at dt resolution: halving dt halves the largest step
    fine = _transition_stacks([True] * 200 + [False] * 300, dt=0.005)
    m2 = Icat(transition_time=0.5)
    y2 = np.array([m2.solve(st).y for st in fine])
    assert np.abs(np.diff(y2, axis=0)).max() < 0.6 * smooth


def test_a_removed_objective_is_dropped_once_its_factor_reaches_zero():
    stacks = _transition_stacks([True] * 10 + [False] * 80)
    method = Icat()
    for st in stacks:
        cmd = method.solve(st)
    last = stacks[-1]
    without = dataclasses.replace(last, levels=(last.levels[0], last.levels[2]), in_action=None)
    np.testing.assert_allclose(cmd.y, Icat().solve(without).y, atol=1e-12)
    assert cmd.diagnostics["a_p/L1_eq"] == 0.0


def test_a_flag_changing_during_a_ramp_restarts_from_the_current_value():
    tracker = TransitionTracker(0.5)
    seq = [True] * 5 + [False] * 20 + [True] * 60
    values = [tracker.compute(["o"], {"o": f}, 0.01 * k)["o"] for k, f in enumerate(seq)]
    assert np.abs(np.diff(values)).max() < 0.05
    assert 0.0 < min(values) < 1.0 and values[-1] == 1.0


def test_without_actions_every_factor_is_one():
    st = _stack(0)
    a = Icat().solve(st)
    b = Icat().solve(dataclasses.replace(st, in_action={o.name: True for o in st.objectives()}))
    np.testing.assert_allclose(a.y, b.y)
    assert not any(k.startswith("a_p/") for k in a.diagnostics)
    assert all(b.diagnostics[f"a_p/{o.name}"] == 1.0 for o in st.objectives())


# --- saturation ---------------------------------------------------------------------------


def _fast_stack(seed: int) -> Stack:
    st = _stack(seed)
    levels = tuple(
        Level(lv.name, tuple(dataclasses.replace(o, gain=30.0 * o.gain) for o in lv.objectives))
        for lv in st.levels
    )
    return dataclasses.replace(st, levels=levels)


@pytest.mark.parametrize("floor", [0.0, 0.2])
@pytest.mark.parametrize("name", ["icat", "icat_dp"])
def test_saturation_keeps_every_component_within_its_budget(name, floor):
    kw = {
        "max_joint_rate": 0.3,
        "max_linear_velocity": 0.2,
        "max_angular_velocity": 0.1,
        "budget_floor": floor,
    }
    exceeded = 0
    for seed in range(20):
        st = _fast_stack(seed)
        budget = compute_budget(st.n_arm, st.n_vehicle, dict(DEFAULTS, **kw))
        for backend in ("numba", "numpy"):
            cmd = make_method(name, backend=backend, **kw).solve(st)
            assert cmd.ok
            assert np.all(np.abs(cmd.qdot) <= budget[: st.n_arm] + 1e-12)
            if name == "icat" or st.vehicle_tick:
                assert np.all(np.abs(cmd.v) <= budget[st.n_arm :] + 1e-12)
        free = make_method(name, saturation=False).solve(st)
        exceeded += bool(np.any(np.abs(free.qdot) > budget[: st.n_arm]))
        assert 0.0 <= cmd.diagnostics["icat/saturation_factor"] <= 1.0
    assert exceeded > 10  # without the budget these stacks ask for more


def test_saturation_scales_each_level_uniformly():
    # one level: its step keeps its direction, scaled into the budget
    st = _fast_stack(2)
    one = dataclasses.replace(st, levels=st.levels[:1])
    free = Icat(saturation=False, final_level=False).solve(one).y
    sat = Icat(final_level=False, max_joint_rate=0.05).solve(one).y
    f = np.linalg.norm(sat) / np.linalg.norm(free)
    assert f < 1.0
    np.testing.assert_allclose(sat, f * free, atol=1e-12)


def test_a_used_up_budget_stops_later_steps_along_it_and_nothing_else():
    s_max = np.array([0.1, 0.1])
    s_min = -s_max
    first = np.array([0.3, 0.0])
    assert saturate(first, s_min, s_max) == pytest.approx(1.0 / 3.0)
    assert s_max[0] == 0.0 and s_min[0] == -0.2  # used up upward, twice the room downward
    assert saturate(np.array([0.0, 0.05]), s_min, s_max) == 1.0  # a zero component: no limit
    assert saturate(np.array([1e-17, 0.05]), s_min, s_max) == 0.0  # tpik: the level freezes
    assert saturate(np.array([-0.1, 0.0]), s_min, s_max) == 1.0
    # with a floor a level may still use 10 % of the original budget along a used-up component
    s_max, s_min = np.array([0.0, 0.1]), np.array([-0.2, -0.1])
    floor = 0.1 * np.array([0.1, 0.1])
    assert saturate(np.array([0.02, 0.0]), s_min, s_max, floor) == pytest.approx(0.5)


# --- the two-pass coordinator -------------------------------------------------------------


def _split_lists(st: Stack) -> Stack:
    arm = tuple(lv for lv in st.levels if np.abs(lv.jacobian[:, : st.n_arm]).max() > 0)
    return dataclasses.replace(st, arm_levels=arm or st.levels, vehicle_levels=st.levels)


@pytest.mark.parametrize("arm_velocity", ["measured", "computed"])
def test_icat_dp_holds_v_on_arm_only_ticks(arm_velocity):
    method = IcatDP(arm_velocity=arm_velocity)
    for seed in range(8):
        st = _stack(seed)
        tick = method.solve(st)
        off = method.solve(dataclasses.replace(st, vehicle_tick=False))
        np.testing.assert_array_equal(off.v, st.v_held)
        if arm_velocity == "measured":  # pass 2 does not depend on the tick
            np.testing.assert_allclose(off.qdot, tick.qdot, atol=1e-12)
        else:  # pass 2 holds the vehicle at the held command
            held = IcatDP().solve(dataclasses.replace(st, v_measured=st.v_held))
            np.testing.assert_allclose(off.qdot, held.qdot, atol=1e-12)


def test_icat_dp_pass_one_is_the_centralized_icat_vehicle_velocity():
    for seed in range(8):
        st = _stack(seed)
        np.testing.assert_allclose(IcatDP().solve(st).v, Icat().solve(st).v, atol=1e-12)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_icat_dp_pass_two_reproduces_the_measured_vehicle_velocity(backend):
    method = IcatDP(backend=backend)
    for seed in range(8):
        st = _stack(seed)
        top = vehicle_level(st.n_arm, st.n_vehicle, st.v_measured)
        res = method.run_pass(st.levels, st.n, None, method.budget(st), top)
        assert res.y is not None
        np.testing.assert_allclose(res.y[st.n_arm :], st.v_measured, atol=1e-12)
        np.testing.assert_allclose(method.solve(st).qdot, res.y[: st.n_arm], atol=1e-12)


def test_icat_dp_arm_compensates_the_measured_vehicle_motion():
    # one arm-reachable equality: given the vehicle's measured twist, the arm alone achieves
    # the task's reference rate (J_a qdot + J_v v_measured = xdot)
    st = random_stack(np.random.default_rng(7), [LevelSpec(3)])
    o = st.levels[0].objectives[0]
    for v in np.random.default_rng(8).standard_normal((4, st.n_vehicle)) * 0.1:
        cmd = IcatDP(**EXACT).solve(dataclasses.replace(st, v_measured=v))
        rate = o.jacobian[:, : st.n_arm] @ cmd.qdot + o.jacobian[:, st.n_arm :] @ v
        np.testing.assert_allclose(rate, -o.gain * o.value, atol=1e-9)


# --- parameters and diagnostics -----------------------------------------------------------


def test_bad_parameters_list_the_valid_options():
    with pytest.raises(ParamError, match="rml"):
        make_method("icat", pinv_form="svd")
    with pytest.raises(ParamError, match="singular_threshold"):
        make_method("icat", no_such_parameter=1)
    with pytest.raises(ParamError, match="measured"):
        make_method("icat_dp", arm_velocity="guessed")
    with pytest.raises(ParamError, match="> 0"):
        make_method("icat", singular_threshold=0.0)


def test_variants_and_flags():
    assert resolve_method("icat.numpy").make().params["backend"] == "numpy"
    assert resolve_method("icat_dp.numpy").make().params["backend"] == "numpy"
    assert Icat.transitions and IcatDP.transitions
    assert Icat.centralized and not IcatDP.centralized


def test_diagnostics_hold_every_inequality_activation_and_the_saturation():
    st = random_stack(np.random.default_rng(5), paper_like_specs())
    for cmd in (Icat().solve(st), IcatDP().solve(st)):
        names = {f"alpha/{o.name}" for o in st.objectives() if o.is_inequality}
        assert names <= set(cmd.diagnostics)
        assert all(0.0 <= cmd.diagnostics[k] <= 1.0 for k in names)
        assert 0.0 <= cmd.diagnostics["icat/saturation_factor"] <= 1.0
