"""Intermediate desired value (methods.idv): exactness, transitions, continuity, kernel."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_simetti import exact_recursion

from bench.contract import Level, Objective, Stack
from bench.testing import LevelSpec, paper_like_specs, random_stack
from methods.activation.pinv import objective_scale
from methods.idv import IDV, build_idv_rows, recursion_multi, solve_idv

EXACT = {"singular_threshold": 1e-4, "singular_damping": 1e-8}
"""Practically undamped inverses: the hierarchy is the exact one."""

TRANSITION_SPECS = [
    [
        LevelSpec(3, kind="mixed", columns="arm", activation="band"),
        LevelSpec(1, kind="lower", activation="band"),
        LevelSpec(3),
        LevelSpec(3),
    ],
    [
        LevelSpec(1, kind="upper", activation="band"),
        LevelSpec(2, kind="mixed", activation="random"),
        LevelSpec(5),
    ],
]


@pytest.mark.parametrize("seed", range(8))
def test_matches_the_exact_hierarchy_when_every_inequality_is_inactive(seed):
    rng = np.random.default_rng(seed)
    eq = random_stack(rng, [LevelSpec(3), LevelSpec(int(rng.integers(1, 4))), LevelSpec(2)])
    ineq = random_stack(
        rng,
        [
            LevelSpec(4, kind="mixed", activation="inactive"),
            LevelSpec(1, activation="inactive", kind="lower"),
        ],
    )
    # inequalities beyond their bands, interleaved with the equality levels
    levels = (ineq.levels[0], eq.levels[0], ineq.levels[1], *eq.levels[1:])
    st = dataclasses.replace(eq, levels=levels)
    ref = exact_recursion(eq.levels, st.n)
    for backend in ("numba", "numpy"):
        cmd = IDV(backend=backend, **EXACT).solve(st)
        np.testing.assert_allclose(cmd.y, ref, atol=1e-8)
        assert cmd.diagnostics["idv_transitions"] == 0.0


def test_fully_active_inequalities_are_ordinary_tasks():
    row = np.zeros((1, 11))
    row[0, 1] = 1.0
    lim = Objective("q2_upper", "upper", [1.05], row, bound=1.0, band=0.2, gain=2.0)
    rng = np.random.default_rng(2)
    eq = random_stack(rng, [LevelSpec(3), LevelSpec(3)])
    st = dataclasses.replace(eq, levels=(Level("limit", (lim,)), *eq.levels))
    cmd = IDV(**EXACT).solve(st)
    assert cmd.diagnostics["alpha/q2_upper"] == 1.0
    # the reference rate of eq. (16) toward the activation start: -2 (1.05 - 0.8)
    assert cmd.y[1] == pytest.approx(-2.0 * 0.25)
    as_task = Objective("q2", "equality", [1.05 - 0.8], row, gain=2.0)
    ref = exact_recursion((Level("limit", (as_task,)), *eq.levels), st.n)
    np.testing.assert_allclose(cmd.y, ref, atol=1e-8)


def _one_in_transition(value: float, seed: int = 3) -> Stack:
    rng = np.random.default_rng(seed)
    base = random_stack(rng, [LevelSpec(4), LevelSpec(5)])
    ineq = Objective(
        "sweep", "lower", [value], rng.standard_normal((1, 11)), bound=0.0, band=0.5, gain=1.0
    )
    return dataclasses.replace(base, levels=(Level("ineq", (ineq,)), *base.levels))


def test_one_row_in_transition_blends_the_hierarchies_with_and_without_it():
    st = _one_in_transition(0.3)
    method = IDV(**EXACT)
    h = method.solve(st).diagnostics["alpha/sweep"]
    assert 0.0 < h < 1.0
    without = exact_recursion(st.levels[1:], st.n)
    o = st.levels[0].objectives[0]
    rate = o.gain * (o.bound + o.band - o.value)  # eq. (16) toward the activation start
    active = Level(
        "ineq", (Objective("sweep", "equality", -rate / o.gain, o.jacobian, gain=o.gain),)
    )
    with_it = exact_recursion((active, *st.levels[1:]), st.n)
    np.testing.assert_allclose(method.solve(st).y, h * with_it + (1 - h) * without, atol=1e-8)


@pytest.mark.parametrize("seed", range(12))
def test_coupled_desired_values_satisfy_the_idv_equation(seed):
    """(I2) for every row in transition: d_i = h_i r_i + (1 - h_i) J_i ybar_i, with ybar_i the
    hierarchy without row i given the other rows' solved desired values."""
    st = random_stack(np.random.default_rng(seed), TRANSITION_SPECS[seed % 2])
    rows = build_idv_rows(st.levels, "cosine", "activation_start", "spectral", 1e-3)
    trans = np.flatnonzero(rows.h < 1.0)
    if trans.size < 2:
        pytest.skip("fewer than two rows in transition")
    res = solve_idv(rows, st.n, 1e-4, 1e-8, "cosine", 1e-10, correct=False)
    # recover d from y: run the hierarchy with d = r on active rows and unknowns elsewhere
    rhs = np.zeros((rows.jac.shape[0], 1 + trans.size))
    rhs[:, 0] = np.where(rows.h < 1.0, 0.0, rows.rate)
    for c, i in enumerate(trans):
        rhs[i, 1 + c] = 1.0
    full = recursion_multi(rows.jac, rows.level, rhs, st.n, 1e-4, 1e-8, "cosine")
    d = np.linalg.lstsq(full[:, 1:], res.y - full[:, 0], rcond=None)[0]
    desired = rhs[:, 0].copy()
    desired[trans] = d
    for c, i in enumerate(trans):
        keep = np.arange(len(desired)) != i
        ybar = recursion_multi(
            rows.jac[keep], rows.level[keep], desired[keep, None], st.n, 1e-4, 1e-8, "cosine"
        )[:, 0]
        expected = rows.h[i] * rows.rate[i] + (1 - rows.h[i]) * rows.jac[i] @ ybar
        assert d[c] == pytest.approx(expected, abs=1e-7 * (1 + abs(expected)))


@pytest.mark.parametrize("params", [EXACT, {}], ids=["exact", "default"])
def test_a_row_entering_its_band_changes_the_command_continuously(params):
    method = IDV(**params)
    edge = 0.5  # bound 0 + band 0.5: h reaches 0 at the activation start
    inside = method.solve(_one_in_transition(edge - 1e-4))
    outside = method.solve(_one_in_transition(edge + 1e-4))
    assert 0.0 < inside.diagnostics["alpha/sweep"] < 1e-6
    assert inside.diagnostics["idv_transitions"] == 1.0
    assert outside.diagnostics["idv_transitions"] == 0.0
    np.testing.assert_allclose(inside.y, outside.y, atol=1e-5)


def test_without_the_damping_correction_the_damped_hierarchy_jumps_at_the_band_edge():
    # why (I6) exists: the bell damping of the lower levels is not transparent to a row
    # asking for what it gets anyway
    raw = IDV(damping_correction=False)
    inside = raw.solve(_one_in_transition(0.5 - 1e-4)).y
    outside = raw.solve(_one_in_transition(0.5 + 1e-4)).y
    assert np.abs(inside - outside).max() > 1e-3


def _max_step(method: IDV, values: np.ndarray) -> float:
    ys = np.array([method.solve(_one_in_transition(v)).y for v in values])
    return float(np.abs(np.diff(ys, axis=0)).max())


@pytest.mark.parametrize("params", [EXACT, {}], ids=["exact", "default"])
def test_command_is_continuous_when_an_inequality_crosses_into_its_band(params):
    method = IDV(**params)
    steps = {}
    for n in (201, 401, 801):
        values = np.linspace(-0.1, 0.7, n)  # from past the bound to beyond the band
        steps[n] = _max_step(method, values)
    # Lipschitz: halving the step halves the largest change of the command
    assert steps[401] < 0.6 * steps[201]
    assert steps[801] < 0.6 * steps[401]
    # near the band's edge the change is small too (no jump on entering)
    values = np.linspace(0.5 - 1e-3, 0.5 + 1e-3, 41)
    assert _max_step(method, values) < 1e-3


@pytest.mark.parametrize(
    "variant", [{}, EXACT, {"activation": "smoothstep", "reference_point": "bound"}]
)
def test_numba_kernel_agrees_with_numpy_reference(variant):
    nb, ref = IDV(backend="numba", **variant), IDV(backend="numpy", **variant)
    # undamped, the paper-like stacks (14 joint-limit rows of rank 7) are so ill-conditioned
    # that two correct evaluations (an SVD and a Gram eigen-decomposition) drift apart
    specs = [*TRANSITION_SPECS] if variant is EXACT else [paper_like_specs(), *TRANSITION_SPECS]
    for seed in range(30):
        st = random_stack(np.random.default_rng(seed), specs[seed % len(specs)])
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        np.testing.assert_allclose(a.y, b.y, atol=1e-8 * (1 + np.abs(b.y).max()))
        assert a.diagnostics == pytest.approx(b.diagnostics, abs=1e-12)


def test_row_scaling_is_applied_to_rows_and_rates():
    st = _one_in_transition(0.3)
    rows = build_idv_rows(st.levels, "cosine", "activation_start", "spectral", 1e-3)
    o = st.levels[0].objectives[0]
    c = objective_scale(o.jacobian)
    np.testing.assert_allclose(rows.jac[0], o.jacobian[0] / c)
    assert rows.rate[0] == pytest.approx(o.gain * (0.5 - 0.3) / c)
