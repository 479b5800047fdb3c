"""Gradient projection (Liegeois 1977): task rate untouched, cost decreasing, continuity."""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract import Level, Objective, Stack
from bench.params import ParamError
from bench.perf import paper_stack
from bench.registry import make_method, method_tags
from bench.testing import LevelSpec, random_stack
from methods.gradient_projection import GradientProjection, compute_penetration

# inequality levels in or near their bands, a 6-row task, the vehicle-motion level
SPECS = [
    LevelSpec(rows=6, kind="mixed", columns="arm", activation="band"),
    LevelSpec(rows=2, kind="lower", activation="random"),
    LevelSpec(rows=6),
    LevelSpec(rows=4, columns="vehicle"),
]


def _stack(rng: np.random.Generator, well_conditioned: bool = True) -> Stack:
    """A random stack with the paper's vehicle-motion level (v = 0: selection rows); with
    ``well_conditioned`` the task's rows are orthogonal of norm 2 (every singular value
    above the damping threshold: the task is feasible and non-singular)."""
    stack = random_stack(rng, SPECS)
    task = stack.levels[2].objectives[0]
    q, _ = np.linalg.qr(rng.standard_normal((stack.n, 6)))
    rows = 2.0 * q.T if well_conditioned else task.jacobian
    ee = Objective("ee_position", "equality", task.value, rows, gain=task.gain)
    nv = stack.n_vehicle
    sel = np.hstack([np.zeros((nv, stack.n_arm)), np.eye(nv)])
    vm = Objective("vehicle_motion", "equality", np.zeros(nv), sel)
    levels = (*stack.levels[:2], Level("ee_position", (ee,)), Level("vehicle_motion", (vm,)))
    return Stack(levels=levels, n_arm=stack.n_arm, n_vehicle=stack.n_vehicle, dt=stack.dt)


def test_registered_for_the_comparison() -> None:
    assert {"compared", "continuity"} <= set(method_tags("gradient_projection"))


@pytest.mark.parametrize("weight", [1.0, 10.0])
def test_task_rate_is_unaffected_by_the_secondary_term(weight: float) -> None:
    rng = np.random.default_rng(0)
    m = make_method("gradient_projection", vehicle_weight=weight)
    for _ in range(20):
        stack = _stack(rng)
        pg = m.build(stack)
        cmd = m.solve(stack)
        assert cmd.ok and pg.in_band > 0
        ee = stack.levels[2].objectives[0]
        assert np.linalg.norm(pg.N @ pg.z) > 1e-3  # the secondary term does act
        # the task is met exactly, whatever the secondary term
        np.testing.assert_allclose(ee.jacobian @ cmd.y, -ee.gain * ee.value, atol=1e-12)
        np.testing.assert_allclose(ee.jacobian @ (cmd.y - pg.y_task), 0.0, atol=1e-12)


def test_without_gains_the_command_is_the_task_solution() -> None:
    rng = np.random.default_rng(1)
    stack = _stack(rng)
    m = make_method("gradient_projection", gradient_gain=0.0, vehicle_damping=0.0)
    pg = m.build(stack)
    ref = make_method("gradient_projection.numpy", gradient_gain=0.0, vehicle_damping=0.0)
    np.testing.assert_array_equal(ref.solve(stack).y, pg.y_task)
    np.testing.assert_allclose(m.solve(stack).y, pg.y_task, rtol=0, atol=1e-14)  # compiled
    np.testing.assert_allclose(pg.y_task, np.linalg.pinv(pg.J) @ pg.xdot, atol=1e-12)


def _cost(stack: Stack, kappa: float, y: np.ndarray, tau: float) -> float:
    """H of eq. (2) with every objective moved by tau * (J_o y) (weights frozen)."""
    h = 0.0
    for lv in stack.levels:
        for o in lv.objectives:
            if o.kind == "equality":
                continue
            sigma = float(o.value[0])
            e0 = compute_penetration(o.kind, sigma, o.bound, o.band)
            if e0 <= 0.0:
                continue
            c = max(float(np.linalg.norm(o.jacobian)), 1e-3)
            e = compute_penetration(o.kind, sigma + tau * float(o.jacobian[0] @ y), o.bound, o.band)
            h += 0.5 * kappa * o.gain * e * e / c**2
    return h


@pytest.mark.parametrize(
    ("well_conditioned", "weight"), [(True, 1.0), (False, 1.0), (True, 10.0), (False, 10.0)]
)
def test_projected_gradient_decreases_the_cost_to_first_order(
    well_conditioned: bool, weight: float
) -> None:
    rng = np.random.default_rng(2)
    kappa = 1.5
    m = make_method("gradient_projection", gradient_gain=kappa, vehicle_weight=weight)
    for _ in range(20):
        stack = _stack(rng, well_conditioned)
        pg = m.build(stack)
        secondary = pg.N @ pg.z
        grad = pg.grad_H + pg.grad_V
        # the combined cost's first-order change along the secondary term
        rate = float(grad @ secondary)
        assert rate <= 1e-12
        if well_conditioned and weight == 1.0:  # P is the orthogonal projector
            np.testing.assert_allclose(rate, -float(secondary @ secondary), rtol=1e-9)
        # finite-difference check of the inequality cost's gradient along N z
        tau = 1e-6
        h0 = _cost(stack, kappa, secondary, 0.0)
        assert h0 == pytest.approx(pg.cost, rel=1e-12)
        fd = (_cost(stack, kappa, secondary, tau) - _cost(stack, kappa, secondary, -tau)) / (
            2 * tau
        )
        assert fd == pytest.approx(float(pg.grad_H @ secondary), rel=1e-5, abs=1e-12)


def test_inequality_cost_alone_decreases_strictly() -> None:
    rng = np.random.default_rng(3)
    m = make_method("gradient_projection", vehicle_damping=0.0)
    for _ in range(10):
        pg = m.build(_stack(rng))
        assert float(pg.grad_H @ (pg.N @ pg.z)) < 0.0


def test_penetration_is_zero_outside_the_band_and_the_bound_distance_inside() -> None:
    assert compute_penetration("lower", 1.5, 1.0, 0.3) == 0.0
    assert compute_penetration("lower", 1.1, 1.0, 0.3) == pytest.approx(0.2)
    assert compute_penetration("lower", 1.0, 1.0, 0.3) == pytest.approx(0.3)
    assert compute_penetration("upper", 0.5, 1.0, 0.3) == 0.0
    assert compute_penetration("upper", 0.9, 1.0, 0.3) == pytest.approx(0.2)
    assert compute_penetration("equality", 0.0, 0.0, 0.0) == 0.0


def test_command_is_continuous_across_the_band_edge() -> None:
    """A joint row crossing into its band: the command moves by O(change of sigma)."""

    def stack(sigma: float) -> Stack:
        lim = Objective("joint_limit_q1_lower", "lower", [sigma], [[1.0, 0.0, 0.0]], 0.0, 0.5)
        ee = Objective("ee_position", "equality", [0.3], [[1.0, 1.0, 1.0]])
        vm = Objective("vehicle_motion", "equality", [0.0], [[0.0, 0.0, 1.0]])
        levels = (Level("joint_limits", (lim,)), Level("ee", (ee,)), Level("vm", (vm,)))
        return Stack(levels=levels, n_arm=2, n_vehicle=1, dt=0.01)

    m = make_method("gradient_projection")
    sigmas = np.linspace(0.45, 0.55, 41)
    ys = np.array([m.solve(stack(s)).y for s in sigmas])
    steps = np.linalg.norm(np.diff(ys, axis=0), axis=1)
    assert steps.max() <= 2.0 * (sigmas[1] - sigmas[0])


def test_vehicle_weight_gives_the_task_to_the_arm() -> None:
    rng = np.random.default_rng(5)
    for _ in range(5):
        stack = _stack(rng)
        v = [
            make_method("gradient_projection", vehicle_weight=w, gradient_gain=0.0).solve(stack).v
            for w in (1.0, 10.0, 100.0)
        ]
        assert np.linalg.norm(v[2]) < np.linalg.norm(v[1]) < np.linalg.norm(v[0])


def test_vehicle_damping_moves_vehicle_motion_into_the_arm() -> None:
    rng = np.random.default_rng(4)
    for _ in range(5):
        stack = _stack(rng)
        plain = make_method("gradient_projection", vehicle_damping=0.0, gradient_gain=0.0)
        damped = make_method("gradient_projection", vehicle_damping=1.0, gradient_gain=0.0)
        v0 = plain.solve(stack).v
        v1 = damped.solve(stack).v
        assert np.linalg.norm(v1) < np.linalg.norm(v0)


def test_parameters_are_checked() -> None:
    with pytest.raises(ParamError, match="vehicle_damping"):
        make_method("gradient_projection", vehicle_damping=1.5)
    with pytest.raises(ParamError, match="vehicle_weight"):
        make_method("gradient_projection", vehicle_weight=0.5)
    with pytest.raises(ParamError, match="gradient_gain"):
        make_method("gradient_projection", gradient_gain=-1.0)
    assert isinstance(make_method("gradient_projection"), GradientProjection)


@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"vehicle_weight": 10.0, "gradient_gain": 2.0},
        {"vehicle_damping": 0.0, "row_scaling": "frobenius", "singular_shape": "quadratic"},
        {"row_scaling": "none", "vehicle_objectives": ()},
    ],
)
def test_compiled_kernel_agrees_with_the_numpy_reference(variant: dict) -> None:
    nb = make_method("gradient_projection", backend="numba", **variant)
    ref = make_method("gradient_projection", backend="numpy", **variant)
    rng = np.random.default_rng(7)
    errors = []
    for k in range(60):
        st = _stack(rng, well_conditioned=k % 2 == 0) if k % 3 else random_stack(rng, SPECS)
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        errors.append(np.abs(a.y - b.y).max() / (1.0 + np.abs(b.y).max()))
        assert a.diagnostics.keys() == b.diagnostics.keys()
        for key, val in b.diagnostics.items():
            assert a.diagnostics[key] == pytest.approx(val, rel=1e-10, abs=1e-12), key
    assert np.median(errors) < 1e-13
    assert max(errors) < 2e-11


def test_the_registered_numpy_reference_and_the_kernel_agree_on_the_paper_stack() -> None:
    st = paper_stack()
    a = make_method("gradient_projection").solve(st)
    b = make_method("gradient_projection.numpy").solve(st)
    assert a.ok and b.ok and make_method("gradient_projection").params["backend"] == "numba"
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-12)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_non_finite_row_fails_with_a_reason(backend: str) -> None:
    st = _stack(np.random.default_rng(2))
    ee = st.levels[2].objectives[0]
    bad = Objective("ee_position", "equality", np.full(6, np.nan), ee.jacobian, gain=ee.gain)
    levels = (*st.levels[:2], Level("ee_position", (bad,)), st.levels[3])
    cmd = make_method("gradient_projection", backend=backend).solve(
        Stack(levels, st.n_arm, st.n_vehicle, st.dt, validate=False)
    )
    assert not cmd.ok and "non-finite" in cmd.reason
