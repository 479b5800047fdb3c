"""QP methods: cascade back-ends, DAQP hierarchy, weighted QP (agreement, priority, failure).

Tolerances: equality-only hierarchies are compared with an exact lexicographic
least-squares reference (null-space projections with exact pinv) at 1e-8 in y, with tight
solver settings (proxsuite tolerance 1e-11, OSQP 1e-10 with polishing, Clarabel 1e-10).
With inequalities the per-level residuals are compared at 1e-5 (the weakest of DAQP's
soft-constraint regularization and OSQP's first-order accuracy).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bench.contract import Level, Objective, Stack
from bench.params import ParamError
from bench.registry import get_oracle, make_method, resolve_method
from bench.testing import LevelSpec, paper_like_specs, random_stack
from methods import oracle as oracle_module
from methods.hqp.daqp_solver import solve_hierarchy
from methods.hqp.formulation import build_hierarchy, build_hierarchy_fast
from methods.hqp.kernels import equalize_row_norms_nb
from methods.hqp.verify import Certificate, verify_lexicographic
from methods.oracle import lexicographic_optimum
from methods.qp_formulation import (
    BadNumbersError,
    FormulationOptions,
    build_tasks,
    level_residuals,
)

TIGHT = {
    "cascade_qp.proxsuite": {"tolerance": 1e-11, "regularization": 1e-12},
    "cascade_qp.osqp": {
        "tolerance": 1e-10,
        "relative_tolerance": 1e-10,
        "polishing": True,
        "regularization": 1e-12,
    },
    "cascade_qp.cvxpy": {"tolerance": 1e-10, "regularization": 1e-12},
    "hqp_daqp": {},
}
EXACT = list(TIGHT)


# OSQP (first order) reaches 1e-10 on equality hierarchies but not on the degenerate
# frozen sets of conflicting inequality levels: there it runs at 1e-8 with polishing
OSQP_INEQ = {
    "tolerance": 1e-8,
    "relative_tolerance": 1e-8,
    "polishing": True,
    "regularization": 1e-12,
}


def _method(name: str, inequalities: bool = False):
    if inequalities and name == "cascade_qp.osqp":
        return make_method(name, **OSQP_INEQ)
    if inequalities and name == "cascade_qp.cvxpy":
        return make_method(name)  # Clarabel at 1e-9: 1e-10 ends "optimal_inaccurate" here
    return make_method(name, **TIGHT.get(name, {}))


def reference_lexicographic(stack: Stack) -> np.ndarray:
    """Exact min-norm lexicographic least squares of equality levels (null-space recursion)."""
    n = stack.n
    y, P = np.zeros(n), np.eye(n)
    for lv in stack.levels:
        J = np.vstack([o.jacobian for o in lv.objectives])
        r = np.concatenate([-o.gain * (o.value - o.bound) for o in lv.objectives])
        JP = J @ P
        JPp = np.linalg.pinv(JP)
        y = y + JPp @ (r - J @ y)
        P = P - JPp @ JP
    return y


def _random_specs(rng: np.random.Generator) -> list[LevelSpec]:
    specs = []
    for i in range(int(rng.integers(2, 6))):
        rows = int(rng.integers(1, 5))
        specs.append(
            LevelSpec(
                rows=rows,
                rank=int(rng.integers(0, rows + 1)) if rng.random() < 0.3 else None,
                kind=str(rng.choice(["equality", "lower", "upper", "mixed"])),
                conflict_with=int(rng.integers(0, i)) if i and rng.random() < 0.3 else None,
                activation=str(rng.choice(["random", "active", "band", "inactive"])),
            )
        )
    return specs


@pytest.mark.parametrize("name", EXACT)
def test_equality_hierarchies_match_exact_lexicographic_reference(name: str) -> None:
    m = _method(name)
    rng = np.random.default_rng(5)
    for _ in range(6):
        sizes = [int(s) for s in rng.integers(1, 4, size=int(rng.integers(2, 5)))]
        stack = random_stack(rng, [LevelSpec(rows=s) for s in sizes])
        cmd = m.solve(stack)
        assert cmd.ok, cmd.reason
        np.testing.assert_allclose(cmd.y, reference_lexicographic(stack), atol=1e-8)


def test_back_ends_agree_with_cvxpy_and_daqp_on_inequality_stacks() -> None:
    warnings.simplefilter("ignore")
    methods = {n: _method(n, inequalities=True) for n in EXACT}
    rng = np.random.default_rng(123)
    for _ in range(12):
        stack = random_stack(rng, _random_specs(rng))
        ref = methods["cascade_qp.cvxpy"].solve(stack)
        assert ref.ok, ref.reason
        r_ref = level_residuals(stack, ref.y)
        for name in ("cascade_qp.proxsuite", "cascade_qp.osqp", "hqp_daqp"):
            cmd = methods[name].solve(stack)
            assert cmd.ok, f"{name}: {cmd.reason}"
            np.testing.assert_allclose(level_residuals(stack, cmd.y), r_ref, atol=1e-5)


def test_paper_like_stack_gives_the_same_residuals_everywhere() -> None:
    stack = random_stack(np.random.default_rng(0), paper_like_specs())
    _, r_ref = lexicographic_optimum(stack)
    for name in ("cascade_qp.proxsuite", "cascade_qp.osqp", "hqp_daqp"):
        cmd = _method(name, inequalities=True).solve(stack)
        assert cmd.ok, cmd.reason
        np.testing.assert_allclose(level_residuals(stack, cmd.y), r_ref, atol=1e-5)


@pytest.mark.parametrize("name", ["cascade_qp.proxsuite", "cascade_qp.osqp", "hqp_daqp"])
def test_adding_a_lower_level_never_changes_higher_residuals(name: str) -> None:
    m = _method(name, inequalities=True)
    rng = np.random.default_rng(7)
    for _ in range(5):
        specs = _random_specs(rng)
        stack = random_stack(rng, specs)
        extra = random_stack(rng, [LevelSpec(rows=4, conflict_with=None)]).levels[0]
        longer = Stack((*stack.levels, extra), stack.n_arm, stack.n_vehicle, stack.dt)
        a, b = m.solve(stack), m.solve(longer)
        assert a.ok and b.ok, (a.reason, b.reason)
        ra = level_residuals(stack, a.y)
        rb = level_residuals(longer, b.y)[: len(ra)]
        np.testing.assert_allclose(rb, ra, atol=1e-5)


def test_daqp_own_row_normalization_weighs_rows_differently() -> None:
    # level 0 fixes y0; level 1 then has two conflicting rows of norms ~1.4 and ~10 in the
    # remaining freedom: "exact" gives the unweighted optimum, DAQP's own row normalization
    # a visibly different point
    l0 = Objective("fix", "equality", np.array([0.0]), np.array([[1.0, 0.0]]), gain=1.0)
    l1 = Objective("eq", "equality", np.array([-1.0, 0.0]), np.array([[1.0, 1.0], [10.0, 1.0]]))
    stack = Stack((Level("A", (l0,)), Level("B", (l1,))), n_arm=1, n_vehicle=1, dt=0.01)
    exact = make_method("hqp_daqp").solve(stack)
    raw = make_method("hqp_daqp", row_normalization="daqp").solve(stack)
    ref = reference_lexicographic(stack)
    np.testing.assert_allclose(exact.y, ref, atol=1e-7)
    assert np.abs(raw.y - ref).max() > 1e-2


def test_equal_norm_rotation_is_orthogonal_and_equalizes_rows() -> None:
    # orthogonal rows of norms 0.1 to 3 (a compressed level) with a right-hand side column
    rng = np.random.default_rng(1)
    Q0, _ = np.linalg.qr(rng.standard_normal((6, 4)))
    A = Q0.T * np.array([[1.0], [3.0], [0.1], [2.0]])
    W = np.hstack([A, rng.standard_normal((4, 1))])
    W0 = W.copy()
    t = equalize_row_norms_nb(W, np.einsum("ij,ij->i", A, A), 4)
    np.testing.assert_allclose(W.T @ W, W0.T @ W0, atol=1e-12)  # an orthogonal rotation
    np.testing.assert_allclose(np.linalg.norm(W[:, :-1], axis=1) ** 2, t, rtol=1e-10)
    assert t == pytest.approx((1 + 9 + 0.01 + 4) / 4)


def test_hierarchy_is_inspectable_without_solving() -> None:
    stack = random_stack(np.random.default_rng(0), paper_like_specs())
    hqp = build_hierarchy(build_tasks(stack), stack.n, 1.0)
    assert hqp.break_points[-1] == hqp.A.shape[0] == hqp.sense.shape[0]
    assert len(hqp.levels) == len(stack.levels)


def _absurd_stack() -> Stack:
    big = Objective.__new__(Objective)
    for k, v in dict(
        name="nan",
        kind="equality",
        value=np.array([np.nan]),
        jacobian=np.array([[np.inf, 1.0]]),
        bound=0.0,
        band=0.0,
        gain=1.0,
        unit="",
    ).items():
        object.__setattr__(big, k, v)
    return Stack((Level("L", (big,)),), n_arm=1, n_vehicle=1, dt=0.01, validate=False)


@pytest.mark.parametrize("name", [*EXACT, "weighted_qp"])
def test_absurd_stack_fails_with_a_reason_not_an_exception(name: str) -> None:
    cmd = make_method(name).solve(_absurd_stack())
    assert not cmd.ok and cmd.reason
    assert cmd.qdot.shape == (1,) and cmd.v.shape == (1,)


def test_weighted_qp_infeasible_hard_limits_fail_with_a_reason() -> None:
    row = np.array([[1.0, 0.0]])
    lo = Objective("joint_limit_lo", "lower", np.array([-1.0]), row, 0.0, 0.1, 1.0)  # y0 >= 1
    up = Objective("joint_limit_up", "upper", np.array([1.0]), row, 0.0, 0.1, 1.0)  # y0 <= -1
    stack = Stack((Level("joint_limits", (lo, up)),), n_arm=1, n_vehicle=1, dt=0.01)
    cmd = make_method("weighted_qp").solve(stack)
    assert not cmd.ok and "infeasible" in cmd.reason


@pytest.mark.parametrize("solver", ["daqp", "proxsuite"])
def test_weighted_qp_respects_hard_joint_limit_rates(solver: str) -> None:
    m = make_method("weighted_qp", solver=solver)
    rng = np.random.default_rng(3)
    for _ in range(5):
        stack = random_stack(rng, paper_like_specs())
        cmd = m.solve(stack)
        if not cmd.ok:  # rank-deficient random limit rows can be jointly infeasible
            assert "infeasible" in cmd.reason
            continue
        assert np.isfinite(cmd.y).all()
        t0 = build_tasks(stack)[0]
        cy = t0.C @ cmd.y
        assert (cy >= t0.l - 1e-6).all() and (cy <= t0.u + 1e-6).all()


def test_weighted_qp_bounds_proxsuites_iterations() -> None:
    """proxsuite (as the solver and as DAQP's fallback) stops at ``max_iter`` outer
    iterations and ``max_inner_iter`` inner ones: unbounded, one fallback solve on the cost
    curves' 20-level stack ran 10000 outer iterations (159 s)."""
    stack = random_stack(np.random.default_rng(3), paper_like_specs())
    free = make_method("weighted_qp", solver="proxsuite")
    assert free.solve(stack).ok
    settings = free._prox[1].settings
    assert (settings.max_iter, settings.max_iter_in) == (1000, 100)
    m = make_method("weighted_qp", solver="proxsuite", max_iter=1, max_inner_iter=1)
    cmd = m.solve(stack)
    assert not cmd.ok and "MAX_ITER_REACHED" in cmd.reason
    assert make_method("weighted_qp", max_inner_iter=7).params["max_inner_iter"] == 7


def test_weighted_qp_does_not_keep_strict_priorities() -> None:
    rng = np.random.default_rng(11)
    stack = random_stack(rng, [LevelSpec(rows=3), LevelSpec(rows=3, conflict_with=0)])
    exact = make_method("hqp_daqp").solve(stack)
    weighted = make_method("weighted_qp").solve(stack)
    r_exact = level_residuals(stack, exact.y)
    r_weighted = level_residuals(stack, weighted.y)
    assert r_exact[0] < 1e-7
    assert r_weighted[0] > 1e-3  # the lower level pulls the higher one off its optimum
    assert r_weighted[1] < r_exact[1]


def test_invalid_parameters_list_the_options() -> None:
    with pytest.raises(ValueError, match="daqp"):
        make_method("weighted_qp", solver="quadprog")
    with pytest.raises(ValueError, match="exact"):
        make_method("hqp_daqp", row_normalization="none")
    with pytest.raises(ParamError, match="tolerance"):
        make_method("cascade_qp", bogus=1)
    with pytest.raises(ParamError, match="retry_rho_soft"):
        make_method("hqp_daqp", retry_rho_soft=(1e-6, 0.0))
    assert make_method("hqp_daqp", retry_rho_soft=[1e-7]).params["retry_rho_soft"] == (1e-7,)
    assert make_method("weighted_qp", hard_levels=["L0"]).params["hard_levels"] == ("L0",)
    with pytest.raises(ParamError, match="auto"):
        make_method("weighted_qp", hard_levels="joint_limits")


@pytest.mark.parametrize("row_normalization", ["exact", "daqp"])
def test_fast_builder_matches_the_reference_builder(row_normalization: str) -> None:
    # same blocks, senses and levels; rows may differ by a rotation within a multi-row
    # equality level (Jacobi vs SVD), which leaves every level's cost unchanged
    rng = np.random.default_rng(21)
    options = (FormulationOptions(), FormulationOptions("activation", "in_band"))
    for i in range(40):
        stack = random_stack(rng, _random_specs(rng) if i else paper_like_specs())
        for opts in options:
            ref = build_hierarchy(build_tasks(stack, opts), stack.n, 1.0, row_normalization)
            fast = build_hierarchy_fast(stack, opts, 1.0, row_normalization)
            assert fast.A.shape == ref.A.shape and fast.levels == ref.levels
            np.testing.assert_array_equal(fast.break_points, ref.break_points)
            np.testing.assert_array_equal(fast.sense, ref.sense)
            np.testing.assert_allclose(fast.A.T @ fast.A, ref.A.T @ ref.A, atol=1e-10)
            y_ref = solve_hierarchy(ref, 1e-9, 1e-6, 1000).y
            y_fast = solve_hierarchy(fast, 1e-9, 1e-6, 1000, check=False).y
            assert y_ref is not None and y_fast is not None
            np.testing.assert_allclose(
                level_residuals(stack, y_fast, opts), level_residuals(stack, y_ref, opts), atol=1e-5
            )


def test_both_builders_solve_equality_hierarchies_exactly() -> None:
    rng = np.random.default_rng(8)
    fast, ref = make_method("hqp_daqp"), make_method("hqp_daqp", backend="numpy")
    for _ in range(6):
        sizes = [int(s) for s in rng.integers(1, 5, size=int(rng.integers(2, 5)))]
        specs = [LevelSpec(rows=s, rank=max(1, s - 1) if s > 2 else None) for s in sizes]
        stack = random_stack(rng, specs)
        exact = reference_lexicographic(stack)
        np.testing.assert_allclose(fast.solve(stack).y, exact, atol=1e-8)
        np.testing.assert_allclose(ref.solve(stack).y, exact, atol=1e-8)


def test_mixed_level_with_one_equality_row_is_unweighted() -> None:
    # one level: an equality row of norm 3 against a conflicting lower bound of norm 1;
    # the unweighted optimum of (3 y0 - 3)^2 + max(0, 2 - y0)^2 is y0 = 1.1
    eq = Objective("eq", "equality", np.array([-3.0]), np.array([[3.0, 0.0]]), gain=1.0)
    lo = Objective("lo", "lower", np.array([-2.0]), np.array([[1.0, 0.0]]), 0.0, 0.1, 1.0)
    stack = Stack((Level("L", (eq, lo)),), n_arm=1, n_vehicle=1, dt=0.01)
    for backend in ("numba", "numpy"):
        cmd = make_method("hqp_daqp", backend=backend).solve(stack)
        assert cmd.ok, cmd.reason
        np.testing.assert_allclose(cmd.y, [1.1, 0.0], atol=1e-6)


def test_zero_rows_and_absurd_entries_in_the_fast_builder() -> None:
    zero = Objective("flat", "upper", np.array([0.5]), np.array([[0.0, 0.0]]), 0.0, 0.1, 1.0)
    eq = Objective("eq", "equality", np.array([1.0]), np.array([[1.0, 1.0]]), gain=1.0)
    stack = Stack((Level("A", (zero,)), Level("B", (eq,))), n_arm=1, n_vehicle=1, dt=0.01)
    hqp = build_hierarchy_fast(stack)
    ref = build_hierarchy(build_tasks(stack), stack.n, 1.0)
    np.testing.assert_array_equal(hqp.break_points, ref.break_points)  # empty first block
    cmd = make_method("hqp_daqp").solve(stack)
    assert cmd.ok and abs(cmd.y.sum() + 1.0) < 1e-8
    with pytest.raises(BadNumbersError, match="'L'"):
        build_hierarchy_fast(_absurd_stack())
    cmd = make_method("hqp_daqp", backend="numpy").solve(_absurd_stack())
    assert not cmd.ok and cmd.reason


def test_verification_accepts_daqp_answers_and_rejects_perturbed_ones() -> None:
    rng = np.random.default_rng(9)
    accepted = 0
    for _ in range(20):
        stack = random_stack(rng, _random_specs(rng))
        tasks = build_tasks(stack)
        y = solve_hierarchy(build_hierarchy_fast(stack), 1e-9, 1e-6, 1000, check=False).y
        assert y is not None
        accepted += verify_lexicographic(tasks, y) < 0
        d = rng.standard_normal(y.size)
        worse = y + 1e-4 * d / np.linalg.norm(d)
        r, r_worse = level_residuals(stack, y), level_residuals(stack, worse)
        diff = [k for k, (a, b) in enumerate(zip(r, r_worse, strict=True)) if abs(a - b) > 1e-7]
        first = diff[0] if diff else None
        if first is not None and r_worse[first] > r[first]:  # lexicographically worse
            k = verify_lexicographic(tasks, worse)
            assert 0 <= k <= first
    assert accepted >= 18


def test_oracle_skips_the_cascade_when_daqp_is_verified(monkeypatch: pytest.MonkeyPatch) -> None:
    stack = random_stack(np.random.default_rng(0), paper_like_specs())
    r_full = oracle_module.compute_lexicographic_optimum(stack, verify=False).residuals
    from methods.cascade import proxsuite_backend

    def _no_cascade(self: object, stack: Stack) -> None:
        raise AssertionError("the cascade ran although DAQP's answer was verified")

    monkeypatch.setattr(proxsuite_backend.CascadeQpProxsuite, "solve", _no_cascade)
    _, r = lexicographic_optimum(stack)
    np.testing.assert_allclose(r, r_full, atol=1e-7)
    ans = get_oracle("lexicographic").answer(stack)
    assert ans.verified and not ans.reason
    np.testing.assert_allclose(ans.residuals, r_full, atol=1e-7)


def test_oracle_residuals_are_the_formulation_residuals() -> None:
    stack = random_stack(np.random.default_rng(2), paper_like_specs())
    y = np.random.default_rng(3).standard_normal(stack.n)
    np.testing.assert_array_equal(
        get_oracle("lexicographic").residuals(stack, y), level_residuals(stack, y)
    )


def _failed_certificate(exact=None):
    def certify(tasks, y, tol=1e-7):
        res = [t.residual(y) for t in tasks]
        ex = None if exact is None else exact(y)
        ex_res = None if ex is None else [t.residual(ex) for t in tasks]
        return Certificate(False, 0, "forced failure", ex, ex_res, res, [1.0] * len(res), 0)

    return certify


def test_oracle_says_when_its_answer_is_not_verified(monkeypatch: pytest.MonkeyPatch) -> None:
    stack = random_stack(np.random.default_rng(3), paper_like_specs())
    oracle = get_oracle("lexicographic")
    good = oracle.answer(stack)
    assert good.verified and not good.reason
    # no candidate verifies and none has an exact point: the answer is flagged, with why
    monkeypatch.setattr(oracle_module, "certify_lexicographic", _failed_certificate())
    monkeypatch.setattr(oracle_module, "_cascade_answer", lambda st, opts: (good.y + 1.0, ""))
    flagged = oracle.answer(stack)
    assert not flagged.verified and "forced failure" in flagged.reason
    assert "no verified answer" in flagged.reason
    with pytest.raises(RuntimeError, match="not verified"):  # a plain pair cannot flag it
        lexicographic_optimum(stack)
    # a candidate whose crossover produced a certified exact point: that point is the answer
    monkeypatch.setattr(
        oracle_module, "certify_lexicographic", _failed_certificate(lambda y: good.y)
    )
    out = oracle_module.compute_lexicographic_optimum(stack)
    assert out.verified and out.source == "crossover"
    np.testing.assert_array_equal(out.y, good.y)
    # every solver failing: NaN, unverified, and the compatibility function raises
    monkeypatch.setattr(oracle_module, "_daqp_answer", lambda *a: (None, "daqp forced"))
    monkeypatch.setattr(oracle_module, "_cascade_answer", lambda st, opts: (None, "forced"))
    none = oracle.answer(stack)
    assert not none.verified and "daqp forced" in none.reason and np.isnan(none.y).all()
    with pytest.raises(RuntimeError, match="daqp forced"):
        lexicographic_optimum(stack)


def test_oracle_default_rho_soft_is_the_methods() -> None:
    from methods.hqp.method import HqpDaqp

    default = next(p.default for p in HqpDaqp.PARAMS if p.name == "rho_soft")
    assert oracle_module.RHO_SOFT == default == 1e-7


def test_strict_variant_is_daqp_alone() -> None:
    spec = resolve_method("hqp_daqp.strict")
    assert spec.base == "hqp_daqp" and spec.params["fallback"] is False
    assert spec.make().params["fallback"] is False
