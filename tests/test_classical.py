"""The equality-converted null-space recursion (the paper's section 2 / 3.1 baseline)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_simetti import RNG_SPECS, equality_stack, lexicographic_reference

from bench import registry
from bench.contract import Level, Objective, Stack
from bench.params import ParamError
from bench.perf import paper_stack
from bench.testing import LevelSpec, random_stack
from methods._dls_kernels import _pinv_nb
from methods.activation.pinv import pinv_with_singular_values
from methods.classical import Classical


@pytest.mark.parametrize("seed", range(10))
def test_equality_hierarchy_agrees_with_lexicographic_least_squares(seed):
    st = equality_stack(seed)  # eta = 0.01: away from near-conflicts the hierarchy is exact
    y = Classical(singular_threshold=0.01).solve(st).y
    np.testing.assert_allclose(y, lexicographic_reference(st), atol=1e-8)


def _row(j: int) -> np.ndarray:
    r = np.zeros((1, 11))
    r[0, j] = 1.0
    return r


def test_satisfied_inequality_still_imposes_a_rate_toward_its_interior_point():
    o = Objective("mu", "lower", [0.5], _row(0), bound=0.05, band=0.03, gain=2.0)
    st = Stack((Level("mu", (o,)),), n_arm=7, n_vehicle=4, dt=0.01)
    for f in (1.0, 0.5):
        y = Classical(interior_fraction=f).solve(st).y
        assert y[0] == pytest.approx(-2.0 * (0.5 - (0.05 + f * 0.03)))


def test_joint_limit_pair_drives_the_joint_to_the_middle_of_the_interior_points():
    lo = Objective("q1_lower", "lower", [0.4], _row(0), bound=-1.0, band=0.2, gain=1.0)
    up = Objective("q1_upper", "upper", [0.4], _row(0), bound=2.0, band=0.2, gain=1.0)
    st = Stack((Level("joint_limits", (lo, up)),), n_arm=7, n_vehicle=4, dt=0.01)
    y = Classical().solve(st).y
    assert y[0] == pytest.approx(-(0.4 - 0.5))


@pytest.mark.parametrize("seed", range(6))
def test_adding_a_lower_level_never_changes_a_higher_residual(seed):
    rng = np.random.default_rng(seed)
    st = random_stack(
        rng,
        [
            LevelSpec(3, kind="mixed"),
            LevelSpec(3, rank=2),
            LevelSpec(2, conflict_with=1),
            LevelSpec(4),
            LevelSpec(3),
        ],
    )
    method = Classical(singular_threshold=1e-7)
    for k in range(1, len(st.levels)):
        y_short = method.solve(Stack(st.levels[:k], 7, 4, 0.01)).y
        y_long = method.solve(Stack(st.levels[: k + 1], 7, 4, 0.01)).y
        for lv in st.levels[:k]:
            np.testing.assert_allclose(lv.jacobian @ y_short, lv.jacobian @ y_long, atol=1e-9)


def test_invalid_parameters_are_rejected():
    with pytest.raises(ValueError, match=">= 0"):
        Classical(interior_fraction=-1)
    with pytest.raises(ParamError, match="interior_fraction"):
        Classical(damping=0.1)
    with pytest.raises(ValueError, match="spectral"):
        Classical(row_scaling="max")


@pytest.mark.parametrize("seed", range(6))
def test_objective_scaling_does_not_change_the_undamped_solution(seed):
    st = equality_stack(seed)
    scaled = dataclasses.replace(
        st,
        levels=tuple(
            Level(
                lv.name,
                tuple(
                    dataclasses.replace(o, value=f * o.value, jacobian=f * o.jacobian)
                    for o in lv.objectives
                ),
            )
            for lv, f in zip(st.levels, (0.05, 20.0, 1.0, 3.0, 0.2), strict=False)
        ),
    )
    kw = {"singular_threshold": 1e-9, "singular_damping": 1e-12}
    raw = Classical(row_scaling="none", **kw).solve(scaled).y
    for scaling in ("spectral", "frobenius"):
        np.testing.assert_allclose(
            Classical(row_scaling=scaling, **kw).solve(scaled).y, raw, atol=1e-8
        )
    # with the default damping, the command no longer depends on the objectives' units
    np.testing.assert_allclose(Classical().solve(scaled).y, Classical().solve(st).y, atol=1e-10)


@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"interior_fraction": 0.3, "singular_shape": "quadratic", "singular_threshold": 0.5},
        {"row_scaling": "none"},
        {"row_scaling": "frobenius", "singular_threshold": 0.1, "singular_damping": 0.01},
    ],
)
def test_compiled_kernel_agrees_with_the_numpy_reference(variant):
    nb = Classical(backend="numba", **variant)
    ref = Classical(backend="numpy", **variant)
    errors = []
    for seed in range(60):
        st = random_stack(np.random.default_rng(seed), RNG_SPECS[seed % len(RNG_SPECS)])
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        errors.append(np.abs(a.y - b.y).max() / (1.0 + np.abs(b.y).max()))
    # typical agreement is 1e-15 on scaled rows, 1e-13 on raw ones; on rank-deficient levels
    # the damped inverse's condition number (up to ||X||^2 / p_bar(0)) bounds how far two
    # correct evaluations drift apart (undamped, eta 1e-7, they drift by 2e-4 on these
    # stacks: singular values just above eta are inverted exactly; not a test of the kernel)
    assert np.median(errors) < 1e-12
    assert max(errors) < 2e-11


def test_the_registered_numpy_reference_and_the_kernel_agree_on_the_paper_stack():
    st = paper_stack()
    a = registry.resolve_method("classical").make().solve(st)
    b = registry.resolve_method("classical.numpy").make().solve(st)
    assert a.ok and b.ok
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-12)
    assert registry.resolve_method("classical").make().params["backend"] == "numba"


def test_a_one_row_level_takes_the_closed_form_of_its_svd():
    rng = np.random.default_rng(3)
    for scale in (1.0, 0.2, 1e-3, 0.0):
        x = scale * rng.standard_normal((1, 11))
        got = _pinv_nb(x, 0.3, 0.04, 0)
        want, _ = pinv_with_singular_values(x, 0.3, 0.04)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, abs(want).max()))


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_a_non_finite_row_fails_naming_its_level(backend):
    st = random_stack(np.random.default_rng(0), [LevelSpec(2), LevelSpec(3, kind="mixed")])
    lv = st.levels[1]
    bad = dataclasses.replace(lv.objectives[0], value=np.array([np.nan]))
    levels = (st.levels[0], Level(lv.name, (bad, *lv.objectives[1:])))
    cmd = Classical(backend=backend).solve(Stack(levels, 7, 4, 0.01, validate=False))
    assert not cmd.ok and repr(lv.name) in cmd.reason


def test_rows_of_the_wrong_width_fail_with_a_reason():
    o = Objective("e", "equality", np.zeros(2), np.ones((2, 9)))
    cmd = Classical().solve(Stack((Level("e", (o,)),), 7, 4, 0.01, validate=False))
    assert not cmd.ok and "columns" in cmd.reason
