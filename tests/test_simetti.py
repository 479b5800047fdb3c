"""The activation-function recursion (eqs. 25-44): kernel agreement, limit cases, continuity."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import pytest

from bench.contract import Level, Objective, Stack
from bench.testing import LevelSpec, paper_like_specs, random_stack
from methods.activation.functions import LevelTerms, compute_activation, compute_level_terms
from methods.activation.pinv import objective_scale, p_bar, regularized_pinv
from methods.activation.recursion import solve_recursion_numpy
from methods.activation.simetti import Simetti

RNG_SPECS = [
    paper_like_specs(),
    [LevelSpec(4, rank=2), LevelSpec(6, rank=3, kind="mixed"), LevelSpec(3, rank=0), LevelSpec(5)],
    [
        LevelSpec(3),
        LevelSpec(3, conflict_with=0),
        LevelSpec(2, kind="lower", conflict_with=0, activation="active"),
        LevelSpec(3, kind="mixed", activation="band"),
        LevelSpec(12, rank=11),
    ],
]


def lexicographic_reference(stack: Stack) -> np.ndarray:
    """Exact lexicographic least squares of the Stack's equality levels."""
    return exact_recursion(stack.levels, stack.n)


def exact_recursion(levels: Sequence[Level], n: int) -> np.ndarray:
    """Exact lexicographic least squares of equality ``levels`` on ``n`` columns (exact pinv,
    exact projectors: the Siciliano-Slotine recursion)."""
    y = np.zeros(n)
    null = np.eye(n)
    for lv in levels:
        jac = lv.jacobian
        rate = np.concatenate([-o.gain * (o.value - o.bound) for o in lv.objectives])
        x_pinv = np.linalg.pinv(jac @ null, rcond=1e-10)
        y = y + x_pinv @ (rate - jac @ y)
        null = null - x_pinv @ (jac @ null)
    return y


def equality_stack(seed: int) -> Stack:
    rng = np.random.default_rng(seed)
    sizes = rng.choice([1, 2, 3], size=int(rng.integers(2, 5)))
    return random_stack(rng, [LevelSpec(int(m)) for m in sizes])


@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"activation": "smoothstep", "reference_point": "bound"},
        {"singular_shape": "quadratic", "singular_threshold": 0.5},
        {"row_scaling": "none"},
        {"row_scaling": "frobenius", "singular_threshold": 0.1, "singular_damping": 0.01},
        {"equality_scaling": "objective"},
        {"row_scaling": "none", "activation": "binary"},
    ],
)
def test_numba_kernel_agrees_with_numpy_reference(variant):
    nb = Simetti(backend="numba", **variant)
    ref = Simetti(backend="numpy", **variant)
    errors = []
    for seed in range(60):
        st = random_stack(np.random.default_rng(seed), RNG_SPECS[seed % len(RNG_SPECS)])
        a, b = nb.solve(st), ref.solve(st)
        assert a.ok and b.ok, (a.reason, b.reason)
        scale = 1.0 + np.abs(b.y).max()
        errors.append(np.abs(a.y - b.y).max() / scale)
        assert a.diagnostics == pytest.approx(b.diagnostics, abs=1e-15)
    # typical agreement is 1e-14; on rank-deficient levels the damped matrix of eq. (28) has
    # a condition number up to ||H||^2 / p_bar(0) (about 1e4 here), which bounds how far two
    # correct floating-point evaluations can drift apart
    assert np.median(errors) < 1e-13
    assert max(errors) < 2e-11


def test_one_row_pinv_is_eq_28():
    rng = np.random.default_rng(0)
    for scale in (1.0, 0.03, 1e-4):
        h = scale * rng.standard_normal((1, 11))
        for a in (0.0, 0.2, 0.7, 1.0):
            norm = np.linalg.norm(h)
            den = a * a * norm**2 + (1 - a) + p_bar(np.array([norm]), 0.05, 0.01)[0]
            expected = a * h.T / den  # eq. (28)
            np.testing.assert_allclose(
                regularized_pinv(h, np.array([a]), 0.05, 0.01), expected, atol=1e-15
            )


def test_full_activation_without_regularization_is_the_plain_pinv():
    rng = np.random.default_rng(1)
    for rank in (3, 2):  # full row rank and rank deficient
        h = rng.standard_normal((3, rank)) @ rng.standard_normal((rank, 11))
        got = regularized_pinv(h, np.ones(3), threshold=1e-6, damping=0.01)
        np.testing.assert_allclose(got, np.linalg.pinv(h), atol=1e-10)  # eq. (26), case 1


def test_zero_activation_gives_zero_pinv_and_identity_projector():
    rng = np.random.default_rng(2)
    h = rng.standard_normal((3, 11))
    assert not regularized_pinv(h, np.zeros(3), 0.05, 0.01).any()  # eq. (26), case 2
    # in the recursion, a level with alpha = 0 leaves the rest of the hierarchy unchanged
    lower = random_stack(rng, [LevelSpec(3), LevelSpec(2)])
    inactive = random_stack(rng, [LevelSpec(3, kind="mixed", activation="inactive")])
    both = dataclasses.replace(lower, levels=(*inactive.levels, *lower.levels))
    np.testing.assert_allclose(Simetti().solve(both).y, Simetti().solve(lower).y, atol=1e-14)


def test_inactive_row_does_not_damp_a_parallel_active_row():
    # a joint's lower- and upper-limit rows are parallel; only the violated one is in force
    row = np.zeros((1, 11))
    row[0, 2] = 1.0
    lo = Objective("q3_lower", "lower", [0.9], row, bound=-1.0, band=0.2, gain=1.0)
    up = Objective("q3_upper", "upper", [1.1], row, bound=1.0, band=0.2, gain=1.0)
    st = Stack((Level("joint_limits", (lo, up)),), n_arm=7, n_vehicle=4, dt=0.01)
    y = Simetti().solve(st).y
    assert y[2] == pytest.approx(-1.0 * (1.1 - 0.8))  # sigma_dot = sigma_dot_ref exactly


@pytest.mark.parametrize("seed", range(10))
def test_equality_hierarchy_agrees_with_lexicographic_least_squares(seed):
    # the default eta = 0.3 damps any row that keeps less than 30 % of its own norm after the
    # higher levels; away from such near-conflicts (eta = 0.01 here) the hierarchy is exact
    st = equality_stack(seed)
    ref = lexicographic_reference(st)
    for backend in ("numba", "numpy"):
        y = Simetti(backend=backend, singular_threshold=0.01).solve(st).y
        np.testing.assert_allclose(y, ref, atol=1e-8)


def _sweep_stack(value: float, rng_seed: int = 3) -> Stack:
    rng = np.random.default_rng(rng_seed)
    base = random_stack(rng, [LevelSpec(5), LevelSpec(6)])  # uses every dof
    ineq = Objective(
        "sweep", "lower", [value], rng.standard_normal((1, 11)), bound=0.0, band=0.5, gain=1.0
    )
    return dataclasses.replace(base, levels=(Level("ineq", (ineq,)), *base.levels))


def _max_step(method: Simetti, values: np.ndarray) -> float:
    ys = np.array([method.solve(_sweep_stack(v)).y for v in values])
    return float(np.abs(np.diff(ys, axis=0)).max())


def test_output_is_lipschitz_across_the_band_whereas_binary_switch_jumps():
    smooth = Simetti(activation="cosine")
    binary = Simetti(activation="binary")
    steps = {}
    for n in (401, 801):
        values = np.linspace(-0.15, 0.65, n)  # from past the bound to beyond the band
        h = values[1] - values[0]
        steps[n] = (_max_step(smooth, values), _max_step(binary, values), h)
    (s1, b1, h1), (s2, b2, h2) = steps[401], steps[801]
    assert s1 / h1 < 50.0 and s2 / h2 < 50.0  # bounded |dy/dsigma|
    assert s2 < 0.6 * s1  # halving the step halves the largest change: Lipschitz
    assert b2 > 0.9 * b1  # the binary switch's jump does not shrink with the step
    # (with the default row scaling the smooth slope is about 1.4 here, the switch's jump 0.06;
    # with row_scaling="none" about 22 and 3.1)
    assert b2 > 20 * s2


def test_output_is_lipschitz_in_alpha():
    st = _sweep_stack(0.2)
    terms, _ = compute_level_terms(st.levels)
    j, _, r = terms[0]
    ys = []
    alphas = np.linspace(0.0, 1.0, 1001)
    for a in alphas:
        t = [LevelTerms(j, np.array([a]), r), *terms[1:]]
        ys.append(solve_recursion_numpy(t, st.n))
    slope = np.abs(np.diff(np.array(ys), axis=0)).max() / (alphas[1] - alphas[0])
    assert slope < 100.0


def test_activation_is_one_past_the_bound_zero_beyond_the_band_and_monotone():
    for kind in ("cosine", "smoothstep"):
        ts = np.linspace(-0.5, 1.5, 201)
        a = np.array([compute_activation(t, kind) for t in ts])
        assert (a[ts <= 0] == 1).all() and (a[ts >= 1] == 0).all()
        assert (np.diff(a) <= 0).all()


def test_diagnostics_hold_every_inequality_activation():
    st = random_stack(np.random.default_rng(5), paper_like_specs())
    cmd = Simetti().solve(st)
    names = {f"alpha/{o.name}" for o in st.objectives() if o.is_inequality}
    assert set(cmd.diagnostics) == names
    assert all(0.0 <= v <= 1.0 for v in cmd.diagnostics.values())


def _residuals(stack: Stack, y: np.ndarray) -> list[np.ndarray]:
    terms, _ = compute_level_terms(stack.levels)
    return [t.alpha * (t.jacobian @ y - t.reference) for t in terms]


@pytest.mark.parametrize("seed", range(8))
def test_adding_a_lower_level_never_changes_a_higher_residual(seed):
    rng = np.random.default_rng(seed)
    specs = [
        LevelSpec(3, kind="mixed", activation=str(rng.choice(["active", "inactive"]))),
        LevelSpec(3, rank=2),
        LevelSpec(2, kind="mixed", activation="active", conflict_with=1),
        LevelSpec(4),
        LevelSpec(3),
    ]
    st = random_stack(rng, specs)
    method = Simetti(singular_threshold=1e-7)
    for k in range(1, len(st.levels)):
        short = dataclasses.replace(st, levels=st.levels[:k])
        longer = dataclasses.replace(st, levels=st.levels[: k + 1])
        r_short = _residuals(short, method.solve(short).y)
        r_long = _residuals(short, method.solve(longer).y)
        for a, b in zip(r_short, r_long, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_invalid_parameters_list_the_valid_options():
    with pytest.raises(ValueError, match="smoothstep"):
        Simetti(activation="sigmoid")
    with pytest.raises(ValueError, match="activation_start"):
        Simetti(reference_point="middle")
    with pytest.raises(ValueError, match="numpy"):
        Simetti(backend="jax")
    with pytest.raises(ValueError, match=r"must be in \(0, "):
        Simetti(singular_damping=0.0)
    with pytest.raises(ValueError, match="spectral"):
        Simetti(row_scaling="max")
    with pytest.raises(ValueError, match="> 0"):
        Simetti(scale_floor=0.0)


def test_defaults_depend_on_the_scaling():
    p = Simetti().params
    assert (p["singular_threshold"], p["singular_damping"]) == (0.3, 0.04)
    raw = Simetti(row_scaling="none").params
    assert (raw["singular_threshold"], raw["singular_damping"]) == (0.05, 0.01)
    explicit = Simetti(row_scaling="none", singular_threshold=0.2).params
    assert (explicit["singular_threshold"], explicit["singular_damping"]) == (0.2, 0.01)


def _scaled_stack(seed: int, activation: str) -> Stack:
    """Levels of very different row norms (0.05 to 20), as the paper's objectives."""
    rng = np.random.default_rng(seed)
    st = random_stack(
        rng,
        [
            LevelSpec(2, kind="mixed", activation=activation),
            LevelSpec(1),
            LevelSpec(3),
            LevelSpec(2),
        ],
    )
    levels = []
    for k, lv in enumerate(st.levels):
        f = (0.05, 20.0, 1.0, 3.0)[k]
        objs = tuple(
            dataclasses.replace(
                o, value=f * o.value, jacobian=f * o.jacobian, bound=f * o.bound, band=f * o.band
            )
            for o in lv.objectives
        )
        levels.append(Level(lv.name, objs))
    return dataclasses.replace(st, levels=tuple(levels))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("activation", ["active", "inactive"])
def test_objective_scaling_does_not_change_the_unregularized_solution(seed, activation):
    # alpha in {0, 1} and no singular-value damping: a scalar row and its rate divided by the
    # same c define the same constraint (eq. 26, 39), a vector objective scaled uniformly keeps
    # its least-squares minimizer
    st = _scaled_stack(seed, activation)
    kw = {"singular_threshold": 1e-9, "singular_damping": 1e-12}
    raw = Simetti(row_scaling="none", backend="numpy", **kw).solve(st).y
    for scaling in ("spectral", "frobenius"):
        for backend in ("numba", "numpy"):
            got = Simetti(row_scaling=scaling, backend=backend, **kw).solve(st).y
            np.testing.assert_allclose(got, raw, atol=1e-8)


def test_scaled_one_row_is_eq_28_on_the_unit_row():
    rng = np.random.default_rng(4)
    eta, damping = 0.3, 0.04
    for scale in (20.0, 1.0, 0.05):
        jac = scale * rng.standard_normal((1, 11))
        for value in (0.08, 0.062, 0.04):  # inactive, in the band, past the bound
            o = Objective("mu", "lower", [value], jac, bound=0.05, band=0.03, gain=0.5)
            st = Stack((Level("mu", (o,)),), n_arm=7, n_vehicle=4, dt=0.01)
            terms, _ = compute_level_terms(st.levels)
            (_, (a,), (ref,)) = terms[0]
            c = objective_scale(jac)
            assert c == pytest.approx(np.linalg.norm(jac))
            h = jac / c  # unit row: eq. (28) with ||h|| = 1 and reference ref / c
            den = a * a + (1 - a) + p_bar(np.array([a]), eta, damping)[0] * 0.0
            expected = (a * h.T / den * a * ref / c).ravel()
            y = Simetti(singular_threshold=eta, singular_damping=damping).solve(st).y
            np.testing.assert_allclose(y, expected, atol=1e-14)
            raw = Simetti(row_scaling="none", singular_threshold=1e-9).solve(st).y
            if a in (0.0, 1.0):  # the unscaled, unregularized limit: the same command
                np.testing.assert_allclose(y, raw, atol=1e-12)


def test_scaling_makes_the_regularization_independent_of_the_objective_unit():
    base = _scaled_stack(0, "active")
    for f in (0.01, 1.0, 100.0):  # the same objectives expressed in another unit
        lv = base.levels[0]
        objs = tuple(
            dataclasses.replace(
                o, value=f * o.value, jacobian=f * o.jacobian, bound=f * o.bound, band=f * o.band
            )
            for o in lv.objectives
        )
        st = dataclasses.replace(base, levels=(Level(lv.name, objs), *base.levels[1:]))
        np.testing.assert_allclose(Simetti().solve(st).y, Simetti().solve(base).y, atol=1e-10)


def test_zero_row_stays_zero_under_scaling():
    row = np.zeros((1, 11))
    o = Objective("flat", "lower", [0.0], row, bound=0.05, band=0.03, gain=1.0)
    st = Stack((Level("flat", (o,)),), n_arm=7, n_vehicle=4, dt=0.01)
    assert objective_scale(row) == pytest.approx(1e-3)
    for backend in ("numba", "numpy"):
        cmd = Simetti(backend=backend).solve(st)
        assert cmd.ok and not cmd.y.any()


def _anisotropic_stack(scales: tuple[float, ...], above: Objective | None = None) -> Stack:
    """One zeroed-vector equality objective whose rows have singular values ``scales``, with
    an optional inequality level above it."""
    rng = np.random.default_rng(7)
    u, _ = np.linalg.qr(rng.standard_normal((len(scales), len(scales))))
    v, _ = np.linalg.qr(rng.standard_normal((11, len(scales))))
    jac = u @ np.diag(scales) @ v.T
    ee = Objective("ee", "equality", rng.standard_normal(len(scales)), jac, gain=0.5)
    levels = (Level("ee", (ee,)),)
    if above is not None:
        levels = (Level("above", (above,)), *levels)
    return Stack(levels, n_arm=7, n_vehicle=4, dt=0.01)


def test_direction_scaling_leaves_a_well_posed_equality_undamped():
    # singular values 1 and 0.15: one number per objective measures the weak direction
    # against the strong one (0.15 < eta = 0.3: damped); by direction it is exact
    st = _anisotropic_stack((1.0, 0.6, 0.15))
    exact = lexicographic_reference(st)
    for backend in ("numba", "numpy"):
        directions = Simetti(backend=backend).solve(st).y  # the default
        np.testing.assert_allclose(directions, exact, atol=1e-12)
        objective = Simetti(equality_scaling="objective", backend=backend).solve(st).y
        assert np.abs(objective - exact).max() > 1e-2


def test_direction_scaling_still_damps_a_real_singularity_and_a_conflict():
    # a direction below eta^2 = 0.09 of the strongest is damped; so is a direction an
    # inequality in force above takes: both leave the equality's residual nonzero
    weak = _anisotropic_stack((1.0, 0.6, 0.05))
    exact = lexicographic_reference(weak)
    y = Simetti(equality_scaling="directions").solve(weak).y
    assert np.abs(y - exact).max() > 1e-2
    free = _anisotropic_stack((1.0, 0.6, 0.4))
    row = free.levels[0].jacobian[2:3] + 0.05 * np.random.default_rng(1).standard_normal((1, 11))
    wall = Objective("wall", "lower", [-0.01], row, bound=0.0, band=0.1, gain=1.0)  # past it
    st = _anisotropic_stack((1.0, 0.6, 0.4), above=wall)
    ee = st.levels[1].objectives[0]
    y = Simetti(equality_scaling="directions").solve(st).y
    residual = ee.jacobian @ y + ee.gain * ee.value
    assert np.linalg.norm(residual) > 1e-3  # the conflicting direction is given up
    assert wall.jacobian @ y == pytest.approx(1.0 * 0.11)  # the inequality is met exactly


def test_variants_of_the_seed_family_resolve_to_their_documented_parameters():
    from bench.registry import method_tags, resolve_method

    binary = resolve_method("simetti.binary").params
    assert binary["activation"] == "binary" and binary["row_scaling"] == "spectral"
    for name in ("simetti.paper", "simetti_dp.paper"):
        p = resolve_method(name).params
        assert (p["row_scaling"], p["singular_threshold"], p["singular_damping"]) == (
            "none",
            0.3,
            0.04,
        )
    for name in ("simetti.binary", "simetti.paper", "simetti_dp.paper"):
        assert set(method_tags(name)) == {"compared", "continuity"}
    assert {"compared", "continuity", "paper_figures"} <= set(method_tags("simetti"))


def test_binary_activation_inserts_and_removes_the_task():
    for value, expected in ((0.2, 0.0), (0.14, 1.0), (0.04, 1.0)):  # outside, band, past
        o = Objective("mu", "lower", [value], np.ones((1, 11)), bound=0.05, band=0.1, gain=0.5)
        st = Stack((Level("mu", (o,)),), n_arm=7, n_vehicle=4, dt=0.01)
        cmd = Simetti(activation="binary").solve(st)
        assert cmd.diagnostics["alpha/mu"] == expected
