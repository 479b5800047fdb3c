"""Scenario conformance over every registered scenario (dm_control style)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenarios.catalog import (
    SCENARIOS,
    SUITES,
    WORKSPACE,
    ScenarioError,
    build_configs,
    get_scenario,
    get_suite,
    suite_scenarios,
)
from scenarios.world import World

NAMES = sorted(SCENARIOS)


def _hold_posture_run(name: str, seed: int, duration: float | None = None):
    """Step the scenario's world for its duration holding the arm still and the vehicle on
    station (the world is what is tested here, not a controller)."""
    sc = get_scenario(name)
    wcfg, _, _ = build_configs(sc, seed)
    world = World(wcfg, seed=seed)
    n = round((sc.duration if duration is None else duration) / world.arm_dt)
    qdot = np.zeros(7)
    v = np.zeros(world.n_vehicle)
    samples = []
    for k in range(n):
        vt = world.is_vehicle_tick()
        world.step(qdot, v if vt else None)
        if k % 50 == 0:
            est = world.estimate()
            samples.append(np.concatenate([est.q, est.vehicle_position, est.object_position]))
    return world, np.array(samples)


@pytest.mark.parametrize(
    "name",
    # paper_sim in the default suite; the other scenarios' whole durations run in make test-slow
    [n if n == "paper_sim" else pytest.param(n, marks=pytest.mark.slow) for n in NAMES],
)
def test_scenario_builds_and_steps_its_duration_without_mujoco_warnings(name):
    world, samples = _hold_posture_run(name, seed=0)
    assert world.time == pytest.approx(get_scenario(name).duration, abs=1e-9)
    assert sum(world.warnings().values()) == 0, world.warnings()
    assert np.isfinite(samples).all()


@pytest.mark.parametrize("name", NAMES)
def test_scenario_is_deterministic_under_a_seed(name):
    _, a = _hold_posture_run(name, seed=5, duration=2.0)
    _, b = _hold_posture_run(name, seed=5, duration=2.0)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_object_and_vehicle_start_inside_the_documented_ranges(name, seed):
    wcfg, _, _ = build_configs(get_scenario(name), seed)
    for i, (lo, hi) in enumerate(WORKSPACE):
        assert lo <= wcfg.vehicle_start[i] <= hi
    assert 4.6 <= wcfg.object_position[2] <= 4.8
    assert math.dist(wcfg.object_position, wcfg.vehicle_start) >= 0.9
    world = World(wcfg, seed=seed)
    lo, hi = world.joint_limits()
    q = np.asarray(wcfg.q_start)
    assert np.all(q >= lo) and np.all(q <= hi)


def test_random_family_differs_between_seeds_and_stays_in_range():
    a, _, _ = build_configs(get_scenario("random"), 0)
    b, _, _ = build_configs(get_scenario("random"), 1)
    assert a.object_position != b.object_position
    for s in range(20):
        w, _, _ = build_configs(get_scenario("random"), s)
        assert 2.0 <= w.object_position[0] <= 3.0 and 1.5 <= w.object_position[1] <= 2.5


def test_suites_select_registered_scenarios():
    for name in SUITES:
        assert suite_scenarios(name)
        for s in suite_scenarios(name):
            assert s in SCENARIOS
    assert set(suite_scenarios("paper")) == {"paper_sim", "pool", "harbour"}

    def rates(suite: str) -> list[float]:
        return sorted(build_configs(get_scenario(s), 0)[0].arm_rate for s in suite_scenarios(suite))

    assert rates("continuity") == [50.0, 200.0]  # the committed sweep: a factor 4
    assert rates("continuity_full") == [50.0, 100.0, 200.0, 400.0]


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ({"current.mean_speed": -0.1}, "current.mean_speed"),
        (
            {"object_position": (2.2, 1.1, 4.75), "vehicle_start": (2.15, 1.0, 4.2)},
            "inside the vehicle",
        ),
        ({"vehicle_start": (50.0, 1.0, 3.0)}, r"vehicle_start\[0\] = 50.0 is out of range"),
        ({"object_position": (2.5, 2.0, 3.0)}, r"object_position\[2\] = 3.0 is out of range"),
    ],
)
def test_parameters_outside_their_documented_range_are_rejected(override, match):
    sc = get_scenario("paper_sim").with_overrides(world=override)
    with pytest.raises(ScenarioError, match=match):
        build_configs(sc, 0)


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ScenarioError, match="paper_sim"):
        get_scenario("atlantis")
    with pytest.raises(ScenarioError, match="standard"):
        get_suite("everything")
