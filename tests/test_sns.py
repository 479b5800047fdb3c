"""Saturation in the null space (methods.sns): rate bounds, saturation, scaling, kernel."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.contract import Level, Objective, Stack
from bench.testing import LevelSpec, paper_like_specs, random_stack
from methods.set_based import SetBased
from methods.sns import SNS, compute_rate_bounds, joint_limit_column

N_ARM, N_VEH = 7, 4
N = N_ARM + N_VEH


def joint_limit_level(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> Level:
    """The joint-limit level of the scenarios: value q, unit rows, bound = hard limit."""
    objs = []
    for i in range(len(q)):
        row = np.zeros((1, N))
        row[0, i] = 1.0
        for kind, b in (("lower", lower[i]), ("upper", upper[i])):
            objs.append(
                Objective(f"joint_limit_q{i + 1}_{kind}", kind, [q[i]], row, bound=b, band=0.2)
            )
    return Level("joint_limits", tuple(objs))


def bounded_stack(rng: np.random.Generator, specs, gain: float = 3.0, arm_only: bool = False):
    """A random stack below a joint-limit level with joints spread over their ranges
    (some within a few mrad of a limit, some past one)."""
    lower = rng.uniform(-2.5, -1.0, N_ARM)
    upper = rng.uniform(1.0, 2.5, N_ARM)
    q = rng.uniform(lower, upper)
    near = rng.random(N_ARM) < 0.4
    q[near] = np.where(rng.random(near.sum()) < 0.5, lower[near], upper[near]) + rng.uniform(
        -0.01, 0.01, near.sum()
    )
    base = random_stack(rng, specs, n_arm=N_ARM, n_vehicle=N_VEH)
    levels = []
    for lv in base.levels:
        objs = []
        for o in lv.objectives:
            jac = o.jacobian.copy()
            if arm_only:
                jac[:, N_ARM:] = 0.0
            objs.append(dataclasses.replace(o, jacobian=jac, gain=o.gain * gain))
        levels.append(Level(lv.name, tuple(objs)))
    return dataclasses.replace(base, levels=(joint_limit_level(q, lower, upper), *levels)), (
        q,
        lower,
        upper,
    )


EQ_SPECS = [LevelSpec(3), LevelSpec(3), LevelSpec(4, columns="vehicle")]
MIXED_SPECS = [
    LevelSpec(1, kind="upper", activation="band"),
    LevelSpec(1, kind="lower", columns="arm", activation="band"),
    LevelSpec(3),
    LevelSpec(3),
]


def test_rate_bounds_follow_position_velocity_and_braking():
    q = np.array([0.0, 0.99, 1.0005, 1.2, -1.0 + 1e-4])
    lo, hi = compute_rate_bounds(q, np.full(5, -1.0), np.full(5, 1.0), 1.0, 4.0, 0.01)
    assert lo[0] == -1.0 and hi[0] == 1.0  # far from both limits: the velocity limit
    assert hi[1] == pytest.approx(np.sqrt(2 * 4.0 * 0.01))  # braking distance at A
    assert lo[1] == -1.0
    assert hi[2] == pytest.approx(-0.05) and lo[2] == -1.0  # 0.5 mrad past: back within T
    assert hi[3] == pytest.approx(-1.0) and lo[3] == hi[3]  # far past: the largest recovery
    assert lo[4] == pytest.approx(-1e-4 / 0.01)  # within 2 A T^2 of a limit: position term
    assert (lo <= hi).all()


def test_only_unit_joint_rows_are_read_as_joint_limits():
    lv = joint_limit_level(np.zeros(N_ARM), -np.ones(N_ARM), np.ones(N_ARM))
    assert [joint_limit_column(o, N_ARM) for o in lv.objectives[:4]] == [0, 0, 1, 1]
    o = lv.objectives[0]
    assert joint_limit_column(dataclasses.replace(o, jacobian=2 * o.jacobian), N_ARM) == -1
    assert joint_limit_column(dataclasses.replace(o, name="camera_distance"), N_ARM) == -1


@pytest.mark.parametrize("specs", [EQ_SPECS, MIXED_SPECS], ids=["equalities", "with_set_tasks"])
@pytest.mark.parametrize("arm_only", [False, True], ids=["uvms", "arm_only"])
def test_no_joint_rate_bound_is_exceeded(specs, arm_only):
    method = SNS()
    saturated = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        st, (q, lower, upper) = bounded_stack(rng, specs, arm_only=arm_only)
        cmd = method.solve(st)
        assert cmd.ok, cmd.reason
        lo, hi = compute_rate_bounds(q, lower, upper, 1.0, 4.0, st.dt)
        assert (cmd.qdot >= lo - 1e-9).all() and (cmd.qdot <= hi + 1e-9).all()
        assert cmd.diagnostics["sns_clipped"] == 0.0  # held by the algorithm, not the clip
        saturated += cmd.diagnostics["sns_saturated"] > 0
    assert saturated >= 10  # the bounds were actually in play


def test_without_saturation_sns_is_the_plain_exact_recursion():
    loose = {"velocity_limit": 1e6, "acceleration_limit": 1e12, "position_horizon": 1e-9}
    for seed in range(20):
        rng = np.random.default_rng(seed)
        st, _ = bounded_stack(rng, MIXED_SPECS if seed % 2 else EQ_SPECS, gain=1.0)
        # joints inside their ranges: move them to the middle so no bound is near
        lv = st.levels[0]
        objs = tuple(dataclasses.replace(o, value=np.zeros(1)) for o in lv.objectives)
        st = dataclasses.replace(st, levels=(Level(lv.name, objs), *st.levels[1:]))
        a = SNS(**loose).solve(st)
        same = {"near_margin": 0.5, "vehicle_weight": 1.0}  # sns's defaults
        b = SetBased(recursion="exact", selection="fewest_frozen", **same).solve(
            dataclasses.replace(st, levels=st.levels[1:])
        )
        assert a.diagnostics["sns_saturated"] == 0.0
        np.testing.assert_allclose(a.y, b.y, atol=1e-12)


def test_task_scales_are_in_zero_one_and_dropped_tasks_are_counted():
    seen_scaled = 0
    for seed in range(60):
        rng = np.random.default_rng(seed)
        st, _ = bounded_stack(rng, EQ_SPECS, gain=20.0, arm_only=True)
        d = SNS().solve(st).diagnostics
        scales = [v for k, v in d.items() if k.startswith("scale/")]
        assert scales and all(0.0 <= s <= 1.0 for s in scales)
        assert sum(s == 0.0 for s in scales) == d["sns_tasks_dropped"]
        seen_scaled += any(0.0 < s < 1.0 for s in scales)
    assert seen_scaled >= 10


def test_an_infeasible_first_task_is_scaled_along_its_direction():
    # one 3-row task on the arm only, asking 10 times what the velocity limit allows
    rng = np.random.default_rng(4)
    jac = np.zeros((3, N))
    jac[:, :N_ARM] = rng.standard_normal((3, N_ARM))
    xd = 10.0 * jac @ np.concatenate([np.ones(N_ARM), np.zeros(N_VEH)])
    task = Objective("task", "equality", -xd, jac, gain=1.0)
    lv = joint_limit_level(np.zeros(N_ARM), -3 * np.ones(N_ARM), 3 * np.ones(N_ARM))
    st = Stack((lv, Level("task", (task,))), n_arm=N_ARM, n_vehicle=N_VEH, dt=0.01)
    for backend in ("numba", "numpy"):
        # undamped inverses (tiny eta): the scaled task is then met exactly
        cmd = SNS(backend=backend, singular_threshold=1e-4, singular_damping=1e-8).solve(st)
        s = cmd.diagnostics["scale/task"]
        assert 0.0 < s < 1.0
        assert np.abs(cmd.qdot).max() == pytest.approx(1.0)
        np.testing.assert_allclose(jac @ cmd.y, s * xd, rtol=1e-8)  # direction kept


@pytest.mark.parametrize("variant", [{}, {"selection": "max_norm"}, {"velocity_limit": 0.3}])
def test_numba_kernel_agrees_with_numpy_reference(variant):
    nb = SNS(backend="numba", **variant)
    ref = SNS(backend="numpy", **variant)
    for seed in range(40):
        rng = np.random.default_rng(seed)
        if seed % 3 == 2:
            st = random_stack(rng, paper_like_specs())
        else:
            st, _ = bounded_stack(rng, MIXED_SPECS if seed % 3 else EQ_SPECS, arm_only=seed % 2)
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        np.testing.assert_allclose(a.y, b.y, atol=1e-9 * (1 + np.abs(b.y).max()))
        assert a.diagnostics.keys() == b.diagnostics.keys()
        for k, v in a.diagnostics.items():
            assert v == pytest.approx(b.diagnostics[k], abs=1e-9), k


def test_a_joint_past_its_limit_is_driven_back():
    st, _ = bounded_stack(np.random.default_rng(1), EQ_SPECS)
    lv = st.levels[0]
    q = np.zeros(N_ARM)
    q[2] = 1.05  # 0.05 rad past an upper limit of 1.0
    objs = []
    for o in lv.objectives:
        i = int(o.name.split("_q")[1].split("_")[0]) - 1
        b = -1.0 if o.kind == "lower" else 1.0
        objs.append(dataclasses.replace(o, value=np.array([q[i]]), bound=b))
    st = dataclasses.replace(st, levels=(Level(lv.name, tuple(objs)), *st.levels[1:]))
    cmd = SNS().solve(st)
    assert cmd.qdot[2] == pytest.approx(-1.0)  # the largest recovery the limits allow
    assert cmd.diagnostics["sns_presaturated"] == 1.0


def test_weighted_variant_gives_the_vehicle_a_smaller_share():
    from bench import registry

    spec = registry.resolve_method("sns.weighted")
    assert spec.params["vehicle_weight"] == 10.0
    plain, weighted = SNS(), spec.make()
    for seed in range(20):
        # two full-rank equality levels on arm and vehicle, no joint limits: no saturation
        st = random_stack(
            np.random.default_rng(seed), [LevelSpec(3), LevelSpec(3)], n_arm=N_ARM, n_vehicle=N_VEH
        )
        a, b = plain.solve(st), weighted.solve(st)
        assert np.linalg.norm(b.v) < np.linalg.norm(a.v)


@pytest.mark.slow
def test_weighted_variant_completes_the_transitions_grasp():
    # sns (w = 1) presses a finger on the box 0.105 m short of the grasp: docs/decisions.md, sns
    from bench.runner import RunSpec, run

    spec = RunSpec.create(
        "test", "transitions", "sns.weighted", fidelity_every=0, anatomy=False, duration=12.5
    )
    row = run(spec).row
    assert row["status"] == "ok", row["reason"]
    assert row["action_time/grasp"] < 9.0  # grasp done by 12.4 s (approach 3.5 s)
