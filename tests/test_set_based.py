"""Set-based task priority (methods.set_based): modes, inward property, recursions, kernel."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_simetti import exact_recursion

from bench.contract import Level, Objective, Stack
from bench.params import ParamError
from bench.registry import make_method, resolve_method
from bench.testing import LevelSpec, paper_like_specs, random_stack
from methods.activation.functions import compute_position
from methods.set_based import SetBased
from methods.set_based._reference import mask_order

NEAR_SPECS = [
    [  # inside the bands: the all-frozen mode always holds every task
        LevelSpec(3, kind="mixed", columns="arm", activation="band"),
        LevelSpec(1, kind="lower", activation="band"),
        LevelSpec(1, kind="upper", columns="vehicle", activation="band"),
        LevelSpec(3),
        LevelSpec(3),
        LevelSpec(4, columns="vehicle"),
    ],
    [
        LevelSpec(2, kind="mixed", activation="band"),
        LevelSpec(2, kind="lower", columns="arm", activation="band"),
        LevelSpec(6),
    ],
]

PAST_SPECS = [  # some tasks past their bounds
    LevelSpec(4, kind="mixed", columns="arm", activation="random"),
    LevelSpec(1, kind="lower", activation="active"),
    LevelSpec(2, kind="upper", activation="band"),
    LevelSpec(3),
    LevelSpec(3),
]

VARIANTS = [
    {},
    {"recursion": "exact", "selection": "fewest_frozen"},
    {"selection": "min_norm"},
    {"frozen_reference": "bound", "near_margin": 1.0},
    {"frozen_position": "own_level", "selection": "fewest_frozen"},
    {"max_modes": 3},
    {"row_scaling": "none", "recursion": "exact"},
]


def _near_objectives(stack: Stack, margin: float) -> list[Objective]:
    return [
        o
        for lv in stack.levels
        for o in lv.objectives
        if o.is_inequality and compute_position(o.kind, float(o.value[0]), o.bound, o.band) < margin
    ]


def _outward_rates(stack: Stack, y: np.ndarray, margin: float) -> list[float]:
    """Outward rate of each near task per unit of its own row norm (> 0: pointing out)."""
    out = []
    for o in _near_objectives(stack, margin):
        rate = float(o.jacobian[0] @ y) / max(np.linalg.norm(o.jacobian), 1e-3)
        out.append(-rate if o.kind == "lower" else rate)
    return out


@pytest.mark.parametrize(
    "variant", VARIANTS, ids=lambda v: ",".join(f"{k}={x}" for k, x in v.items()) or "default"
)
def test_numba_kernel_agrees_with_numpy_reference(variant):
    nb = SetBased(backend="numba", **variant)
    ref = SetBased(backend="numpy", **variant)
    specs = [paper_like_specs(), *NEAR_SPECS, PAST_SPECS]
    for seed in range(40):
        st = random_stack(np.random.default_rng(seed), specs[seed % len(specs)])
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        np.testing.assert_allclose(a.y, b.y, atol=1e-10 * (1 + np.abs(b.y).max()))
        assert a.diagnostics == b.diagnostics


@pytest.mark.parametrize(
    "variant",
    [
        {},
        # the bell damping of the exact recursion (eta = 0.3 by default) lets lower levels
        # leak into nearly dependent frozen rows; with a small eta the freeze is exact
        {"recursion": "exact", "selection": "fewest_frozen", "singular_threshold": 0.01},
        {"selection": "min_norm"},
    ],
)
def test_every_near_set_task_points_inward(variant):
    method = SetBased(**variant)
    margin = method.params["near_margin"]
    tested = 0
    for seed in range(60):
        st = random_stack(np.random.default_rng(seed), NEAR_SPECS[seed % 2])
        cmd = method.solve(st)
        assert cmd.ok
        # inside the bands holding every task is feasible, so a valid mode always exists
        assert cmd.diagnostics["no_valid_mode"] == 0.0
        rates = _outward_rates(st, cmd.y, margin)
        assert all(r <= 1e-6 for r in rates), rates
        tested += len(rates)
    assert tested > 40


def test_inward_property_holds_whenever_a_valid_mode_is_reported():
    method = SetBased()
    margin = method.params["near_margin"]
    fallbacks = 0
    for seed in range(60):
        st = random_stack(np.random.default_rng(seed), PAST_SPECS)
        cmd = method.solve(st)
        assert cmd.ok
        if cmd.diagnostics["no_valid_mode"]:
            fallbacks += 1
            continue
        assert all(r <= 1e-6 for r in _outward_rates(st, cmd.y, margin))
    assert fallbacks < 30  # the fallback is the exception, and it is counted


def test_a_task_pushed_out_by_the_equalities_is_frozen_and_held():
    row = np.zeros((1, 11))
    row[0, 0] = 1.0
    ineq = Objective("q1_upper", "upper", [0.97], row, bound=1.0, band=0.2, gain=1.0)
    # the equality asks joint 1 to move up (outward) at 0.5 rad/s
    eq = Objective("push", "equality", [-0.5], row, bound=0.0, gain=1.0)
    st = Stack((Level("limits", (ineq,)), Level("task", (eq,))), n_arm=7, n_vehicle=4, dt=0.01)
    for variant in ({}, {"recursion": "exact", "selection": "fewest_frozen"}):
        cmd = SetBased(**variant).solve(st)
        assert cmd.diagnostics["frozen_tasks"] == 1.0
        assert cmd.diagnostics["alpha/q1_upper"] == 1.0
        assert cmd.y[0] == pytest.approx(0.0, abs=1e-9)  # held: zero rate inside the set
    # asked to move down (inward) instead, the task is left out and the equality is met
    st_in = dataclasses.replace(
        st, levels=(st.levels[0], Level("task", (dataclasses.replace(eq, value=np.array([0.5])),)))
    )
    cmd = SetBased(recursion="exact", selection="fewest_frozen").solve(st_in)
    assert cmd.diagnostics["frozen_tasks"] == 0.0
    assert cmd.y[0] == pytest.approx(-0.5, rel=1e-6)


def test_mode_order_is_by_number_of_frozen_tasks_then_priority():
    masks, capped = mask_order(3, 100)
    assert masks == [0, 1, 2, 4, 3, 5, 6, 7] and not capped
    masks, capped = mask_order(4, 6)
    assert masks == [0, 1, 2, 4, 8, 3] and capped
    assert mask_order(0, 5) == ([0], False)


@pytest.mark.parametrize("max_modes", [1, 5, 64])
def test_modes_tried_counts_every_mode_up_to_the_cap(max_modes):
    for seed in range(20):
        st = random_stack(np.random.default_rng(seed), NEAR_SPECS[0])
        method = SetBased(max_modes=max_modes)
        k = len(_near_objectives(st, method.params["near_margin"]))
        d = method.solve(st).diagnostics
        assert d["near_tasks"] == k
        assert d["modes_tried"] == min(2**k, max_modes)
        assert d["mode_cap_hit"] == float(2**k > max_modes)
        assert d["frozen_tasks"] == sum(v for key, v in d.items() if key.startswith("alpha/"))


def test_fewest_frozen_stops_at_the_first_valid_mode():
    for seed in range(20):
        st = random_stack(np.random.default_rng(seed), NEAR_SPECS[0])
        first = SetBased(selection="fewest_frozen").solve(st).diagnostics
        every = SetBased(selection="max_norm").solve(st).diagnostics
        assert 1 <= first["modes_tried"] <= every["modes_tried"]
        assert first["mode_cap_hit"] == 0.0


def _equality_stack(seed):
    rng = np.random.default_rng(seed)
    sizes = rng.choice([1, 2, 3], size=int(rng.integers(2, 5)))
    return random_stack(rng, [LevelSpec(int(m)) for m in sizes])


@pytest.mark.parametrize("seed", range(10))
def test_equality_only_stacks_match_the_exact_recursion(seed):
    st = _equality_stack(seed)
    ref = exact_recursion(st.levels, st.n)
    for backend in ("numba", "numpy"):
        cmd = SetBased(
            recursion="exact", singular_threshold=0.01, vehicle_weight=1.0, backend=backend
        ).solve(st)
        np.testing.assert_allclose(cmd.y, ref, atol=1e-8)
        assert cmd.diagnostics["modes_tried"] == 1.0


@pytest.mark.parametrize("seed", range(10))
def test_srmtp_is_the_singularity_robust_sum(seed):
    st = _equality_stack(seed)
    # y = sum_i N_{i-1} J_i^T (J_i J_i^T + l I)^-1 xdot_i, N from the augmented Jacobian
    lam = 1e-4
    y = np.zeros(st.n)
    aug = np.zeros((0, st.n))
    for lv in st.levels:
        j = lv.jacobian
        c = np.linalg.norm(j, 2)  # the spectral row scaling (one objective per level here)
        js = j / c
        rate = np.concatenate([-o.gain * (o.value - o.bound) for o in lv.objectives]) / c
        null = np.eye(st.n) - np.linalg.pinv(aug, rcond=1e-10) @ aug if aug.size else np.eye(st.n)
        y = y + null @ js.T @ np.linalg.solve(js @ js.T + lam * np.eye(len(rate)), rate)
        aug = np.vstack([aug, js])
    for backend in ("numba", "numpy"):
        cmd = SetBased(backend=backend, vehicle_weight=1.0).solve(st)
        np.testing.assert_allclose(cmd.y, y, atol=1e-9)


def test_vehicle_weight_is_the_weighted_minimum_norm():
    # one task, full row rank: the command is W^-1 J^T (J W^-1 J^T)^-1 xdot
    rng = np.random.default_rng(8)
    st = random_stack(rng, [LevelSpec(3)])
    o = st.levels[0].objectives[0]
    w = np.diag(np.r_[np.ones(7), np.full(4, 1 / 10.0)])  # W^-1 with vehicle_weight 10
    j = o.jacobian
    xd = -o.gain * o.value
    ref = w @ j.T @ np.linalg.solve(j @ w @ j.T, xd)
    for backend in ("numba", "numpy"):
        cmd = SetBased(backend=backend, dls_damping=1e-12, vehicle_weight=10.0).solve(st)
        np.testing.assert_allclose(cmd.y, ref, atol=1e-8)


def test_srmtp_equals_the_exact_recursion_on_orthogonal_levels():
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.standard_normal((11, 11)))
    levels = []
    for i, (a, b) in enumerate(((0, 3), (3, 5), (5, 9))):
        levels.append(
            Level(f"L{i}", (Objective(f"e{i}", "equality", rng.standard_normal(b - a), q[a:b]),))
        )
    st = Stack(tuple(levels), n_arm=7, n_vehicle=4, dt=0.01)
    ref = exact_recursion(st.levels, st.n)
    cmd = SetBased(dls_damping=1e-12, vehicle_weight=1.0).solve(st)
    np.testing.assert_allclose(cmd.y, ref, atol=1e-9)


def test_set_tasks_far_from_their_bounds_are_left_out():
    rng = np.random.default_rng(3)
    eq = random_stack(rng, [LevelSpec(3), LevelSpec(3), LevelSpec(4, columns="vehicle")])
    far = random_stack(rng, [LevelSpec(5, kind="mixed", activation="inactive")])
    both = dataclasses.replace(eq, levels=(*far.levels, *eq.levels))
    a = SetBased().solve(both)
    b = SetBased().solve(eq)
    np.testing.assert_array_equal(a.y, b.y)
    assert a.diagnostics["near_tasks"] == 0.0 and a.diagnostics["modes_tried"] == 1.0


def test_variants_resolve_and_parameters_are_checked():
    assert resolve_method("set_based.min_norm").params["selection"] == "min_norm"
    assert resolve_method("set_based.exact").params["recursion"] == "exact"
    with pytest.raises(ParamError, match="max_norm"):
        make_method("set_based", selection="largest")
    with pytest.raises(ParamError, match="valid parameters"):
        make_method("set_based", no_such=1)
    with pytest.raises(ParamError):
        make_method("set_based", near_margin=0.0)
