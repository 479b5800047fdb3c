"""The QP families at their best practice: damped and always-included variants.

Variants ``hqp_daqp.damped``, ``cascade_qp.proxsuite.damped``, ``weighted_qp.damped``,
``weighted_qp.always`` and the ``gradient_projection`` baseline (values chosen by the
sweeps of docs/decisions.md, "qp variants").
The damping of the last level must leave every higher level exactly optimal and make the
last level's optimum continuous in the data where the undamped one jumps.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.contract import Level, Objective, Stack
from bench.registry import make_method, method_tags, resolve_method
from bench.testing import LevelSpec, random_stack
from methods.hqp.formulation import build_hierarchy, build_hierarchy_fast
from methods.qp_formulation import build_tasks, level_residuals

DOCUMENTED = {
    "hqp_daqp.damped": ("hqp_daqp", {"last_level_damping": 1e-3}),
    "cascade_qp.proxsuite.damped": (
        "cascade_qp.proxsuite",
        {"last_level_damping": 1e-3, "regularization": 1e-6, "minimum_norm": False},
    ),
    "weighted_qp.damped": ("weighted_qp", {"regularization": 1e-3}),
    "weighted_qp.always": (
        "weighted_qp",
        {"regularization": 1e-3, "inequality_inclusion": "always"},
    ),
    "gradient_projection": ("gradient_projection", {"gradient_gain": 1.0, "vehicle_weight": 1.0}),
}
"""The variants with the parameters docs/decisions.md documents."""

ROOT = Path(__file__).resolve().parent.parent

# levels with freedom left for the last one: joint-limit-like rows, a task, an inequality
# level, and a last level on the vehicle columns
FREE_LAST = [
    LevelSpec(rows=4, kind="mixed", columns="arm"),
    LevelSpec(rows=3),
    LevelSpec(rows=2, kind="upper"),
    LevelSpec(rows=2, columns="vehicle"),
]


@pytest.mark.parametrize("name", sorted(DOCUMENTED))
def test_variants_resolve_with_documented_parameters(name: str) -> None:
    base, params = DOCUMENTED[name]
    spec = resolve_method(name)
    assert spec.base == base
    for key, value in params.items():
        assert spec.params[key] == value, key
    assert {"compared", "continuity"} <= set(method_tags(name))
    assert make_method(name).solve(random_stack(np.random.default_rng(0), FREE_LAST)).ok


def test_damping_defaults_leave_the_plain_methods_unchanged() -> None:
    for name in ("hqp_daqp", "cascade_qp.proxsuite", "cascade_qp.osqp"):
        assert resolve_method(name).params["last_level_damping"] == 0.0
    assert resolve_method("weighted_qp").params["regularization"] == 1e-6
    assert resolve_method("weighted_qp").params["inequality_inclusion"] == "in_band"


def test_damped_hqp_keeps_every_higher_level_exact() -> None:
    rng = np.random.default_rng(1)
    plain, damped = make_method("hqp_daqp"), make_method("hqp_daqp.damped")
    traded = 0
    for _ in range(12):
        stack = random_stack(rng, FREE_LAST)
        u, d = plain.solve(stack), damped.solve(stack)
        assert u.ok and d.ok, (u.reason, d.reason)
        ru, rd = level_residuals(stack, u.y), level_residuals(stack, d.y)
        np.testing.assert_allclose(rd[:-1], ru[:-1], atol=1e-8)
        assert rd[-1] >= ru[-1] - 1e-8  # the last level trades optimality for damping
        traded += rd[-1] > ru[-1] + 1e-6
    assert traded  # the damping did act on the last level


def test_damped_hierarchy_is_the_damped_least_squares_of_the_last_level() -> None:
    """On an equality hierarchy the damped last level solves, over the optimal set
    y = y1 + P z of the levels above, min ||A (y1 + P z) - b||^2 + lambda ||y1 + P z||^2."""
    rng = np.random.default_rng(2)
    lam = 1e-2
    stack = random_stack(rng, [LevelSpec(rows=3), LevelSpec(rows=2), LevelSpec(rows=3)])
    tasks = build_tasks(stack)
    A1 = np.vstack([t.A for t in tasks[:-1]])
    b1 = np.concatenate([t.b for t in tasks[:-1]])
    y1 = np.linalg.pinv(A1) @ b1
    P = np.eye(stack.n) - np.linalg.pinv(A1) @ A1
    A, b = tasks[-1].A, tasks[-1].b
    M = np.vstack([A @ P, np.sqrt(lam) * P])
    r = np.concatenate([b - A @ y1, -np.sqrt(lam) * y1])
    z = np.linalg.lstsq(M, r, rcond=None)[0]
    cmd = make_method("hqp_daqp", last_level_damping=lam).solve(stack)
    np.testing.assert_allclose(cmd.y, y1 + P @ z, atol=1e-8)


@pytest.mark.parametrize("row_normalization", ["exact", "daqp"])
def test_damped_fast_builder_matches_the_reference(row_normalization: str) -> None:
    rng = np.random.default_rng(3)
    m = make_method("hqp_daqp", last_level_damping=1e-3, row_normalization=row_normalization)
    ref = make_method(
        "hqp_daqp", last_level_damping=1e-3, row_normalization=row_normalization, backend="numpy"
    )
    for _ in range(6):
        stack = random_stack(rng, FREE_LAST)
        fast = build_hierarchy_fast(stack, last_level_damping=1e-3)
        slow = build_hierarchy(build_tasks(stack), stack.n, 1.0, "exact", 1e-3)
        np.testing.assert_array_equal(fast.break_points, slow.break_points)
        np.testing.assert_allclose(m.solve(stack).y, ref.solve(stack).y, atol=1e-9)


def test_damped_last_level_with_inequalities_agrees_with_the_damped_cascade() -> None:
    rng = np.random.default_rng(4)
    specs = [LevelSpec(rows=3), LevelSpec(rows=3, kind="mixed", activation="band")]
    params = {"last_level_damping": 1e-2}
    for _ in range(6):
        stack = random_stack(rng, specs)
        h = make_method("hqp_daqp", **params).solve(stack)
        c = make_method(
            "cascade_qp.proxsuite", tolerance=1e-11, regularization=0.0, **params
        ).solve(stack)
        assert h.ok and c.ok
        np.testing.assert_allclose(h.y, c.y, atol=1e-6)


def flat_last_level_stack(rho: float, delta: float = 1e-3) -> Stack:
    """y = (q1, q2, v): rate bounds |q1|, |q2| <= 1, a task q1 + q2 = 0 and
    v + delta q1 = rho, and the last level min v^2.

    On the task's optimal set (q2 = -q1, v = rho - delta q1) the last level's cost is
    (rho - delta q1)^2: nearly flat, with its minimizer q1 = rho / delta clipped to the
    bound. Undamped, q1 jumps from -1 to +1 as rho crosses 0 (the chattering of the
    paper's vehicle-motion level between two distant optima); damped, it moves by about
    delta rho / (delta^2 + 2 lambda).
    """

    def limit(j: int, kind: str) -> Objective:
        row = np.zeros((1, 3))
        row[0, j] = 1.0
        bound = -1.0 if kind == "lower" else 1.0  # value 0: rate bound |q_j| <= 1
        return Objective(f"joint_limit_q{j + 1}_{kind}", kind, [0.0], row, bound, 0.5, 1.0)

    limits = tuple(limit(j, k) for j in (0, 1) for k in ("lower", "upper"))
    task = Objective("ee_position", "equality", [0.0, -rho], [[1, 1, 0], [delta, 0, 1]])
    vm = Objective("vehicle_motion", "equality", [0.0], [[0, 0, 1]])
    levels = (Level("joint_limits", limits), Level("ee_position", (task,)), Level("vm", (vm,)))
    return Stack(levels=levels, n_arm=2, n_vehicle=1, dt=0.01)


@pytest.mark.parametrize("name", ["hqp_daqp.damped", "cascade_qp.proxsuite.damped"])
def test_damped_last_level_is_continuous_where_the_undamped_one_jumps(name: str) -> None:
    delta = 1e-3
    a, b = flat_last_level_stack(-2 * delta), flat_last_level_stack(2 * delta)
    ds = 4 * delta  # the only data that changed
    undamped = [make_method("hqp_daqp").solve(s).y for s in (a, b)]
    assert np.linalg.norm(undamped[1] - undamped[0]) > 1.0  # q1: -1 -> +1
    m = make_method(name)
    damped = [m.solve(s) for s in (a, b)]
    assert all(c.ok for c in damped)
    step = np.linalg.norm(damped[1].y - damped[0].y)
    assert step < 3.0 * ds  # Lipschitz with a small constant
    for s, c in zip((a, b), damped, strict=True):  # the task is still met exactly
        np.testing.assert_allclose(level_residuals(s, c.y)[:2], 0.0, atol=1e-7)


@pytest.mark.parametrize(
    "name", ["hqp_daqp.damped", "cascade_qp.proxsuite.damped", "weighted_qp.always"]
)
def test_damping_shrinks_the_self_motion_of_a_flat_last_level(name: str) -> None:
    """Undamped, the flat last level buys 2e-3 of vehicle speed with an arm self-motion
    to the rate bound (q1 = -q2 = 1); damped (lambda = 1e-3), the optimum of
    (1 + lambda) (rho - delta q1)^2 + 2 lambda q1^2 is q1 = 1e-3: no self-motion."""
    stack = flat_last_level_stack(2e-3)
    undamped = make_method("hqp_daqp").solve(stack).y
    np.testing.assert_allclose(np.abs(undamped[:2]), 1.0, atol=1e-6)
    damped = make_method(name).solve(stack)
    assert damped.ok
    assert np.linalg.norm(damped.y[:2]) < 1e-2, damped.y
    np.testing.assert_allclose(damped.y[0] + damped.y[1], 0.0, atol=1e-4)  # the task


def in_band_entry_stack(sigma: float) -> Stack:
    """y = (q, v): an elbow-like lower inequality (bound 0, band 1) on q and a task that
    drives q at -5 rad/s; sigma near the band's edge 1."""
    ineq = Objective("elbow_angle", "lower", [sigma], [[1.0, 0.0]], 0.0, 1.0, 1.0)
    task = Objective("ee_position", "equality", [5.0], [[1.0, 0.0]])
    vm = Objective("vehicle_motion", "equality", [0.0], [[0.0, 1.0]])
    levels = (Level("elbow_angle", (ineq,)), Level("ee_position", (task,)), Level("vm", (vm,)))
    return Stack(levels=levels, n_arm=1, n_vehicle=1, dt=0.01)


def test_in_band_inclusion_switches_a_violated_rate_row_on_and_always_does_not() -> None:
    """The row enters at the band's edge with its rate constraint q >= -(sigma - 0) far
    from met (q = -5): in_band jumps, always is continuous (it already held the row)."""
    outside, inside = in_band_entry_stack(1.001), in_band_entry_stack(0.999)
    for name, jumps in (("weighted_qp.damped", True), ("weighted_qp.always", False)):
        m = make_method(name, hard_levels="none")
        q0, q1 = m.solve(outside).qdot[0], m.solve(inside).qdot[0]
        assert bool(abs(q1 - q0) > 1.0) is jumps, (name, q0, q1)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hqp_daqp.damped", "cascade_qp.proxsuite.damped"])
def test_damped_steps_shrink_with_the_control_period(tmp_path: Path, name: str) -> None:
    """Issue 12's done-when: the largest qdot step at 100 Hz is at least 3 times the one at
    400 Hz (a continuous law: 4; measured 0.0722 / 0.0193 = 3.74 for ``hqp_daqp.damped``,
    0.0720 / 0.0192 = 3.74 for the damped cascade, docs/decisions.md, qp variants)."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "bench", "run", "--suite", "continuity", "--scenarios"]
    cmd += ["continuity_100hz", "continuity_400hz", "--methods", name]
    cmd += ["--out", str(out), "--no-progress", "--no-report"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=3600)
    assert res.returncode == 0, res.stderr[-3000:]
    table = pd.read_csv(out / "results.csv").set_index("scenario")
    assert (table["status"] == "ok").all(), table[["status", "reason"]]
    steps = table["max_jump_qdot"]
    ratio = steps["continuity_100hz"] / steps["continuity_400hz"]
    assert ratio >= 3.0, steps.to_dict()


@pytest.mark.parametrize("name", ["hqp_daqp.damped", "cascade_qp.proxsuite.damped"])
def test_damped_answers_verify_against_the_damped_problem_without_second_attempts(name):
    """The certificate judges the damped problem (last level plus sqrt(lambda) I), so a
    damped answer is neither failed nor polished back to the flat undamped optimum."""
    from bench.runner import RunSpec, run

    res = run(RunSpec.create("t", "smoke_paper", name, duration=1.0))
    assert res.row["status"] == "ok", res.row["reason"]
    t = res.trace
    second = [c for c in t.columns if "fallback" in c or "cold_resolve" in c]
    assert second and all(float(t[c].sum()) == 0.0 for c in second)


@pytest.mark.parametrize(
    ("name", "base"),
    [
        ("hqp_daqp.unverified", "hqp_daqp"),
        ("cascade_qp.proxsuite.unverified", "cascade_qp.proxsuite"),
    ],
)
def test_unverified_timing_variants_return_the_solvers_answer_and_say_so(name, base):
    """verify=False: the solver's answer unchanged where it verifies, flagged, never compared."""
    assert "compared" not in method_tags(name) and "continuity" not in method_tags(name)
    assert resolve_method(name).params["verify"] is False
    for seed in range(4):
        specs = [LevelSpec(4, 4, "equality"), LevelSpec(6, 6, "upper"), LevelSpec(5, 5, "equality")]
        st = random_stack(np.random.default_rng(seed), specs)
        exact, fast = make_method(base).solve(st), make_method(name).solve(st)
        assert exact.ok and fast.ok, (exact.reason, fast.reason)
        assert fast.diagnostics["unverified"] == 1.0
        assert "unverified" not in exact.diagnostics
        y = np.concatenate([exact.qdot, exact.v])
        y_fast = np.concatenate([fast.qdot, fast.v])
        assert np.allclose(y_fast, y, atol=1e-6 * max(1.0, float(np.abs(y).max())))
