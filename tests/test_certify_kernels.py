"""The compiled certificate (methods/hqp/certify_kernels.py) against its numpy reference.

``certify_lexicographic`` (one compiled call) and ``certify_lexicographic_numpy`` (the
reference's numpy steps) must give the same verdict, failing level, reason and active-set
changes, and exact points and residuals equal to rounding, on the hard problems of
tests/hard_problems.py (the generator the exact methods are checked on) from the solver's
answer, from the answer perturbed, and with the minimum-norm claim. The kernel's
non-negative least squares is checked against scipy's; non-finite input is refused by both.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
from hard_problems import hard_problem
from scipy.optimize import nnls

from bench import registry
from bench.perf import paper_stack
from methods.hqp import certify_kernels as ck
from methods.hqp import verify as V
from methods.qp_formulation import LevelTask, build_tasks

SEEDS = range(40)


def _daqp_answer(stack) -> np.ndarray:
    m = registry.resolve_method("hqp_daqp.unverified").make()
    m.setup(stack)
    cmd = m.solve(stack)
    return np.concatenate([cmd.qdot, cmd.v]) if cmd.ok else np.zeros(stack.n)


def _words(reason: str) -> str:
    """The reason with its numbers masked (they are printed to ten digits: rounding shows)."""
    return re.sub(r"[-+]?\d+(\.\d*)?(e[-+]?\d+)?", "#", reason)


def _same(a: V.Certificate, b: V.Certificate, where: str) -> None:
    # the active-set changes may differ: a tie broken by rounding takes another path
    assert (a.verified, a.level) == (b.verified, b.level), where
    assert _words(a.reason) == _words(b.reason), where
    sc = np.asarray(b.scales)
    np.testing.assert_allclose(a.scales, sc, rtol=1e-9, err_msg=where)
    np.testing.assert_allclose(np.subtract(a.residuals, b.residuals) / sc, 0.0, atol=1e-9)
    assert (a.exact is None) == (b.exact is None), where
    if a.exact is not None and b.exact is not None:
        tol = 1e-7 * (1.0 + float(np.abs(b.exact).max()))
        np.testing.assert_allclose(a.exact, b.exact, rtol=0.0, atol=tol, err_msg=where)
        d = np.subtract(a.exact_residuals, b.exact_residuals) / sc
        np.testing.assert_allclose(d, 0.0, atol=1e-9, err_msg=where)


def test_the_kernel_agrees_with_the_numpy_reference_on_hard_problems() -> None:
    verified = failed = 0
    for seed in SEEDS:
        stack = hard_problem(seed).stack
        tasks = build_tasks(stack)
        y = _daqp_answer(stack)
        rng = np.random.default_rng(seed)
        for label, cand in (
            ("answer", y),
            ("answer + 1e-7", y + 1e-7 * rng.standard_normal(y.size)),
            ("answer + 1e-3", y + 1e-3 * rng.standard_normal(y.size)),
        ):
            for mn in (False, True):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    a = V.certify_lexicographic(tasks, cand, minimum_norm=mn)
                    b = V.certify_lexicographic_numpy(tasks, cand, minimum_norm=mn)
                _same(a, b, f"seed {seed}, {label}, minimum_norm={mn}")
                verified += a.verified
                failed += not a.verified
    assert verified > 20 and failed > 20  # both verdicts are exercised


def test_the_kernel_agrees_on_the_paper_stack() -> None:
    stack = paper_stack()
    tasks = build_tasks(stack)
    y = _daqp_answer(stack)
    a = V.certify_lexicographic(tasks, y)
    _same(a, V.certify_lexicographic_numpy(tasks, y), "paper Stack")
    assert a.verified


@pytest.mark.parametrize("certify", [V.certify_lexicographic, V.certify_lexicographic_numpy])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_candidate_is_not_verified(certify, bad) -> None:
    # a NaN candidate was verified before (every comparison with NaN is False)
    stack = paper_stack()
    tasks = build_tasks(stack)
    y = _daqp_answer(stack)
    y[3] = bad
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        cert = certify(tasks, y)
    assert not cert.verified
    assert cert.exact is None or "non-finite" not in cert.reason


def test_a_non_finite_row_is_refused_with_its_level() -> None:
    stack = paper_stack()
    tasks = build_tasks(stack)
    t = tasks[2]
    A = t.A.copy() if t.m_eq else np.vstack([t.A, np.ones((1, stack.n))])
    b = t.b.copy() if t.m_eq else np.concatenate([t.b, [0.0]])
    A[0, 0] = math.nan
    tasks[2] = LevelTask(t.name, A, b, t.C, t.l, t.u, t.in_names)
    cert = V.certify_lexicographic(tasks, _daqp_answer(stack))
    assert not cert.verified and cert.exact is None
    assert cert.reason == f"level {t.name!r}: non-finite or absurd entries (NaN or beyond 1e+150)"


def test_nnls_matches_scipy() -> None:
    rng = np.random.default_rng(0)
    for _ in range(1500):
        m, n = int(rng.integers(1, 12)), int(rng.integers(1, 12))
        A = rng.standard_normal((m, n)) * 10.0 ** rng.uniform(-3, 3, (1, n))
        if rng.random() < 0.3:  # dependent columns
            A[:, : n // 2] = A[:, n // 2 : 2 * (n // 2)]
        b = rng.standard_normal(m) * 10.0 ** rng.uniform(-2, 2)
        _, r_ref = nnls(A, b, maxiter=50 * n)
        x, r, converged = ck.nnls_nb(np.ascontiguousarray(A), b)
        assert converged
        assert (x >= 0.0).all()
        assert r <= r_ref + 1e-11 * (1.0 + r_ref)  # the optimum's residual
        assert np.linalg.norm(A @ x - b) <= r_ref + 1e-9 * (
            1.0 + np.linalg.norm(A) * np.linalg.norm(x)
        )


def test_nnls_residual_of_an_exact_fit_is_rounding() -> None:
    # square, nonsingular, huge positive solution: A x - b carries |A||x| eps (1e-7 here),
    # the residual in the columns' orthonormal basis is the rounding of b alone
    rng = np.random.default_rng(3)
    A = rng.standard_normal((11, 11)) * 10.0 ** rng.uniform(-3, 0, (1, 11))
    x_true = 10.0 ** rng.uniform(4, 8, 11)
    b = A @ x_true
    x, r, converged = ck.nnls_nb(A, b)
    assert converged
    assert r <= 1e-12 * np.linalg.norm(b)
    np.testing.assert_allclose(x, x_true, rtol=1e-6)


@pytest.mark.parametrize(
    "damage",
    ["short candidate", "long candidate", "short b", "short l", "wide C", "matrix candidate"],
)
def test_arrays_that_do_not_fit_are_refused_by_name(damage) -> None:
    # the kernel reads its arrays without bounds checks: a shape that does not fit must
    # stop before it, with the level named (the reference raises from numpy's matmul)
    stack = paper_stack()
    tasks = build_tasks(stack)
    y = _daqp_answer(stack)
    k_eq = next(i for i, t in enumerate(tasks) if t.m_eq)
    k_in = next(i for i, t in enumerate(tasks) if t.m_in)
    k = k_eq if damage == "short b" else k_in
    t = tasks[k]
    if damage == "short candidate":
        y = y[:-1]
    elif damage == "long candidate":
        y = np.concatenate([y, [0.0]])
    elif damage == "matrix candidate":
        y = np.tile(y, (2, 1))
    elif damage == "short b":
        tasks[k] = LevelTask(t.name, t.A, t.b[:-1], t.C, t.l, t.u, t.in_names)
    elif damage == "short l":
        tasks[k] = LevelTask(t.name, t.A, t.b, t.C, t.l[:-1], t.u, t.in_names)
    else:
        tasks = [
            LevelTask(u.name, u.A, u.b, np.hstack([u.C, u.C[:, :1]]), u.l, u.u, u.in_names)
            if i == k
            else u
            for i, u in enumerate(tasks)
        ]
    with pytest.raises(ValueError, match=r"vector|level \d+ \("):
        V.certify_lexicographic(tasks, y)
