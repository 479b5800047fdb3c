"""Kanoun cascades in closed loop: degenerate frozen sets, minimum-norm step, second attempts.

In closed loop on ``smoke_paper`` the minimum-norm step of the cascades used to fail whole
runs (proxsuite: primal infeasible at step 29; OSQP: maximum iterations at step 93) on
frozen sets where the last level's y meets every row. The stacks of such a run are
recorded here by a small wrapper method and replayed (they include the tick t = 0.29 s on
which the former proxsuite minimum-norm step reported primal infeasibility); synthetic
frozen sets of the same kind (equalities leaving one or two free directions, inequality
rows active at rounding level or constant on the affine set) check the reduced minimum-norm
step directly. Warm starts may not change the answer: a persistent (warm-started) cascade
and a cold one agree on the recorded stacks, and a warm answer that fails the verification
is solved again cold (``cold_resolve``).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract import Command, Level, Objective, Stack
from bench.registry import make_method
from bench.runner import RunSpec, run
from bench.testing import LevelSpec, random_stack
from methods.cascade import proxsuite_backend
from methods.cascade.driver import MIN_NORM_SLOT, CascadeMethod
from methods.cascade.frozen import Frozen
from methods.oracle import lexicographic_optimum
from methods.qp_formulation import level_residuals

RECORDED: list[Stack] = []


class RecordingCascade(proxsuite_backend.CascadeQpProxsuite):
    """The proxsuite cascade, keeping every Stack it is asked to solve."""

    def solve(self, stack: Stack) -> Command:
        RECORDED.append(stack)
        return super().solve(stack)


@pytest.fixture(scope="module")
def closed_loop_stacks() -> list[Stack]:
    """The Stacks of 1 s of ``smoke_paper`` (100 ticks), recorded from the closed loop."""
    RECORDED.clear()
    spec = RunSpec.create(
        "test",
        "smoke_paper",
        f"{__name__}:RecordingCascade",
        duration=1.0,
        fidelity_every=0,
        anatomy=False,  # its re-solves of the largest steps would be recorded too
    )
    result = run(spec)
    assert result.row["status"] == "ok", result.row["reason"]
    assert (result.trace["diag/fallback_min_norm"] == 0).all()
    stacks = list(RECORDED[1:])  # the first is the untimed setup call on the same stack
    RECORDED.clear()
    return stacks


CASCADES = ["cascade_qp.proxsuite", "cascade_qp.osqp"]


@pytest.mark.parametrize("name", CASCADES)
def test_replayed_closed_loop_stacks_solve_to_the_lexicographic_optimum(
    name: str, closed_loop_stacks: list[Stack]
) -> None:
    assert len(closed_loop_stacks) == 100
    m = make_method(name)  # one instance: warm starts as in the closed loop
    m.setup(closed_loop_stacks[0])
    for stack in closed_loop_stacks:
        cmd = m.solve(stack)
        assert cmd.ok, f"t={stack.time:.2f}: {cmd.reason}"
        assert cmd.diagnostics["fallback_min_norm"] == 0.0, f"t={stack.time:.2f}"
        assert cmd.diagnostics["fallback_levels"] == 0.0, f"t={stack.time:.2f}"
    for stack in closed_loop_stacks[::9]:  # every 9th (the oracle costs a DAQP solve)
        cmd = m.solve(stack)
        _, r_ref = lexicographic_optimum(stack)
        np.testing.assert_allclose(level_residuals(stack, cmd.y), r_ref, atol=1e-6, err_msg=name)


@pytest.mark.slow  # 200 cascade solves a method, half at tight tolerances (3-4 s each)
@pytest.mark.parametrize("name", CASCADES)
def test_warm_and_cold_answers_agree_on_closed_loop_stacks(
    name: str, closed_loop_stacks: list[Stack]
) -> None:
    # the persistent solvers warm-start every level from the previous tick; a cold instance
    # (no warm start, at the second attempt's tighter tolerance) solves the same stacks:
    # the answers agree to the verification's tolerances (every level residual, the
    # minimum-norm point)
    warm = make_method(name)
    tight = {"cascade_qp.proxsuite": 1e-11, "cascade_qp.osqp": 1e-10}[name]
    cold = make_method(name, warm_start=False, tolerance=tight, relative_tolerance=tight)
    warm.setup(closed_loop_stacks[0])
    resolves = 0
    for stack in closed_loop_stacks:
        a, b = warm.solve(stack), cold.solve(stack)
        assert a.ok and b.ok, (a.reason, b.reason)
        resolves += int(a.diagnostics["cold_resolve"])
        ra, rb = level_residuals(stack, a.y), level_residuals(stack, b.y)
        np.testing.assert_allclose(ra, rb, atol=1e-6, err_msg=f"t={stack.time:.2f}")
        scale = 1.0 + np.linalg.norm(b.y)
        assert np.linalg.norm(a.y - b.y) <= 1e-2 * scale, f"t={stack.time:.2f}"
    assert resolves <= 5  # counted, and rare: the warm answers verify


def test_a_warm_answer_that_fails_the_verification_is_solved_again_cold(
    monkeypatch: pytest.MonkeyPatch, closed_loop_stacks: list[Stack]
) -> None:
    from methods.cascade import driver

    m = make_method("cascade_qp.proxsuite")
    m.setup(closed_loop_stacks[0])
    real = driver.certify_lexicographic
    calls: list[int] = []

    def fail_first(tasks, y, tol, minimum_norm=False):
        calls.append(1)
        cert = real(tasks, y, tol, minimum_norm=minimum_norm)
        return cert._replace(verified=False, reason="forced") if len(calls) == 1 else cert

    monkeypatch.setattr(driver, "certify_lexicographic", fail_first)
    cmd = m.solve(closed_loop_stacks[1])
    assert cmd.ok and cmd.diagnostics["cold_resolve"] == 1.0 and len(calls) == 2
    # both attempts failing: a failure with both reasons, never the unverified answer
    monkeypatch.setattr(
        driver,
        "certify_lexicographic",
        lambda tasks, y, tol, minimum_norm=False: real(tasks, y, tol, minimum_norm)._replace(
            verified=False, reason="forced"
        ),
    )
    # with polish (the default), the exact point crossed over from the answer, counted
    polished = m.solve(closed_loop_stacks[2])
    assert polished.ok and polished.diagnostics["fallback_polish"] == 1.0
    strict = make_method("cascade_qp.proxsuite", polish=False)
    strict.setup(closed_loop_stacks[0])
    bad = strict.solve(closed_loop_stacks[2])
    assert not bad.ok and bad.reason.count("forced") >= 2 and "cold" in bad.reason


@pytest.mark.slow  # a closed-loop run (5.5 s); the replayed Stacks stay in the default suite
def test_osqp_cascade_runs_the_closed_loop_without_failure() -> None:
    spec = RunSpec.create("test", "smoke_paper", "cascade_qp.osqp", duration=1.0)
    result = run(spec)
    assert result.row["status"] == "ok", result.row["reason"]
    assert (result.trace["diag/fallback_min_norm"] == 0).all()
    # the second attempts are counted in the results row (ticks with the diagnostic set)
    for key in ("cold_resolve", "fallback_levels", "fallback_min_norm"):
        assert result.row[f"ticks/{key}"] == float((result.trace[f"diag/{key}"] != 0).sum())


def _degenerate_frozen(rng: np.random.Generator, n: int, free: int) -> tuple[Frozen, np.ndarray]:
    """A frozen set as the closed loop builds it, with its exact minimum-norm point.

    E: n - free orthonormal rows. F: rows constant on E y = e (in the row space of E),
    pairs of nearly parallel rows active from both sides at y, and inactive rows. The
    optimal set is then a thin slab through y.
    """
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    E = Q[: n - free]
    y = rng.standard_normal(n)
    e = E @ y
    rows, lo, up = [], [], []
    for _ in range(3):  # constant on the affine set, frozen exactly at their value
        f = rng.standard_normal(n - free) @ E
        rows.append(f)
        v = f @ y
        lo.append(v if rng.random() < 0.5 else -np.inf)
        up.append(v + 1e-17 if lo[-1] == -np.inf else np.inf)
    d = rng.standard_normal(n)
    for s in (1.0, -1.0):  # nearly parallel, one active as a lower, one as an upper bound
        f = s * d + 1e-9 * rng.standard_normal(n)
        rows.append(f)
        lo.append(f @ y)
        up.append(np.inf)
    for _ in range(4):  # inactive rows
        f = rng.standard_normal(n)
        rows.append(f)
        lo.append(f @ y - 1.0)
        up.append(f @ y + 1.0)
    F = np.array(rows)
    return Frozen(E, e, F, np.array(lo), np.array(up)), y


@pytest.mark.parametrize("name", ["cascade_qp.proxsuite", "cascade_qp.osqp"])
@pytest.mark.parametrize("free", [1, 2, 3])
def test_minimum_norm_step_on_degenerate_frozen_sets(name: str, free: int) -> None:
    rng = np.random.default_rng(40 + free)
    m = make_method(name)
    assert isinstance(m, CascadeMethod)
    for _ in range(5):
        frozen, y = _degenerate_frozen(rng, 11, free)
        y_mn, reason, _ = m._minimum_norm(frozen, y)
        assert y_mn is not None, reason
        tol = 10 * m.min_norm_tolerance
        np.testing.assert_allclose(frozen.E @ y_mn, frozen.e, atol=1e-12)
        fy = frozen.F @ y_mn
        assert (fy >= frozen.fl - tol).all() and (fy <= frozen.fu + tol).all()
        assert np.linalg.norm(y_mn) <= np.linalg.norm(y) + tol
        y_ref = _reference_minimum_norm(frozen)
        np.testing.assert_allclose(np.linalg.norm(y_mn), np.linalg.norm(y_ref), atol=1e-6)


def _reference_minimum_norm(frozen: Frozen) -> np.ndarray:
    """min ||y||^2 over the frozen set as it stands, by cvxpy/Clarabel (interior point)."""
    import cvxpy as cp

    y = cp.Variable(frozen.E.shape[1])
    lo, up = np.isfinite(frozen.fl), np.isfinite(frozen.fu)
    cons = [frozen.E @ y == frozen.e]
    cons += [frozen.F[lo] @ y >= frozen.fl[lo], frozen.F[up] @ y <= frozen.fu[up]]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(y)), cons)
    prob.solve(solver="CLARABEL")
    assert y.value is not None, prob.status
    return np.asarray(y.value)


def _conflicting_stack(rng: np.random.Generator) -> Stack:
    specs = [
        LevelSpec(rows=4, kind="lower", activation="active"),
        LevelSpec(rows=3),
        LevelSpec(rows=3, conflict_with=1),
        LevelSpec(rows=4),
    ]
    return random_stack(rng, specs)


def test_a_failing_level_is_solved_again_cold_or_fails_the_tick(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    stack = _conflicting_stack(np.random.default_rng(3))
    exact = make_method("cascade_qp.proxsuite").solve(stack)
    assert exact.ok, exact.reason
    r_exact = level_residuals(stack, exact.y)
    original = proxsuite_backend.CascadeQpProxsuite._solve_level

    def fail_level_2_warm(self, k, task, frozen, cold=False):
        if k == 2 and not cold:
            return None, "forced failure"
        return original(self, k, task, frozen, cold)

    monkeypatch.setattr(proxsuite_backend.CascadeQpProxsuite, "_solve_level", fail_level_2_warm)
    cmd = make_method("cascade_qp.proxsuite").solve(stack)
    assert cmd.ok, cmd.reason
    assert cmd.diagnostics["fallback_levels"] == 1.0  # the counted second attempt
    np.testing.assert_allclose(level_residuals(stack, cmd.y), r_exact, atol=1e-6)
    strict = make_method("cascade_qp.proxsuite", fallback=False).solve(stack)
    assert not strict.ok and "level 2" in strict.reason and "forced failure" in strict.reason

    def fail_level_2(self, k, task, frozen, cold=False):
        if k == 2:
            return None, "proxsuite status PROXQP_MAX_ITER_REACHED (forced)"
        return original(self, k, task, frozen, cold)

    # a level that fails again cold is never frozen at the previous y with ok=True
    monkeypatch.setattr(proxsuite_backend.CascadeQpProxsuite, "_solve_level", fail_level_2)
    cmd = make_method("cascade_qp.proxsuite").solve(stack)
    assert not cmd.ok and "level 2" in cmd.reason and "MAX_ITER" in cmd.reason


def test_every_level_failing_is_a_failure_and_a_solver_exception_propagates(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    stack = _conflicting_stack(np.random.default_rng(4))

    def fail(self, k, task, frozen, cold=False):
        return None, "forced failure"

    monkeypatch.setattr(proxsuite_backend.CascadeQpProxsuite, "_solve_level", fail)
    cmd = make_method("cascade_qp.proxsuite").solve(stack)
    assert not cmd.ok and "forced failure" in cmd.reason

    def boom(self, k, task, frozen, cold=False):
        raise RuntimeError("solver crashed")

    # not a numerical failure: a programming error must fail the run, not become a row
    monkeypatch.setattr(proxsuite_backend.CascadeQpProxsuite, "_solve_level", boom)
    with pytest.raises(RuntimeError, match="solver crashed"):
        make_method("cascade_qp.proxsuite").solve(stack)


def test_a_failing_minimum_norm_step_keeps_the_last_level_solution(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # two levels on three columns: the hierarchy leaves two free directions and an active
    # lower bound, so the minimum-norm step goes to the solver
    row = np.array([[1.0, 0.0, 0.0]])
    fix = Objective("fix", "equality", np.array([0.5]), row, gain=1.0)
    lo = Objective("lo", "lower", np.array([-1.0]), np.array([[0.0, 1.0, 1.0]]), 0.0, 0.1)
    stack = Stack((Level("A", (fix,)), Level("B", (lo,))), n_arm=2, n_vehicle=1, dt=0.01)
    plain = make_method("cascade_qp.proxsuite", minimum_norm=False).solve(stack)
    good = make_method("cascade_qp.proxsuite").solve(stack)
    assert good.ok and good.diagnostics["fallback_min_norm"] == 0.0
    np.testing.assert_allclose(good.y, [-0.5, 0.5, 0.5], atol=1e-7)
    original = proxsuite_backend.CascadeQpProxsuite._solve_level

    def fail_final(self, k, task, frozen, cold=False):
        if k == MIN_NORM_SLOT:
            return None, "forced failure"
        return original(self, k, task, frozen, cold)

    monkeypatch.setattr(proxsuite_backend.CascadeQpProxsuite, "_solve_level", fail_final)
    cmd = make_method("cascade_qp.proxsuite").solve(stack)
    assert cmd.ok and cmd.diagnostics["fallback_min_norm"] == 1.0
    np.testing.assert_allclose(cmd.y, plain.y, atol=1e-12)
    np.testing.assert_allclose(
        level_residuals(stack, cmd.y), level_residuals(stack, good.y), atol=1e-7
    )
    strict = make_method("cascade_qp.proxsuite", fallback=False).solve(stack)
    assert not strict.ok and "minimum-norm step" in strict.reason
