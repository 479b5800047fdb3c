"""Metrics are pure functions of a trace: checked on hand-made traces."""

import math

import numpy as np
import pandas as pd
import pytest

from bench import metrics


def _trace(n=101, dt=0.01):
    t = np.arange(n) * dt
    return pd.DataFrame({"time": t, "vehicle_tick": (np.arange(n) % 10) == 0})


def test_max_jump_finds_the_single_step():
    tr = _trace()
    x = np.zeros(len(tr))
    x[50:] = 0.3
    tr["qdot_cmd/q1"] = x
    tr["qdot_cmd/q2"] = np.linspace(0, 0.1, len(tr))
    assert metrics.max_jump(tr, "qdot_cmd/") == pytest.approx(0.3)


def test_vehicle_jump_only_between_vehicle_ticks():
    tr = _trace()
    v = np.repeat(np.arange(11) * 0.05, 10)[: len(tr)]
    tr["v_cmd/u"] = v
    # held command: consecutive vehicle-tick samples differ by 0.05
    assert metrics.max_jump(tr, "v_cmd/", only_vehicle_ticks=True) == pytest.approx(0.05)


def test_jerk_rms_of_a_parabola_is_its_second_derivative():
    tr = _trace()
    tr["qdot_cmd/q1"] = 0.5 * 2.0 * tr["time"] ** 2  # d2/dt2 = 2
    assert metrics.jerk_rms(tr) == pytest.approx(2.0, rel=1e-6)


def test_continuity_exponent_of_linear_and_constant_jumps():
    dts = np.array([0.02, 0.01, 0.005, 0.0025])
    assert metrics.continuity_exponent(dts, 3.0 * dts) == pytest.approx(1.0)
    assert metrics.continuity_exponent(dts, np.full(4, 0.2)) == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(metrics.continuity_exponent(dts[:1], dts[:1]))


def test_violation_of_a_lower_bound():
    tr = _trace(n=11, dt=0.1)
    tr["obj/mu"] = [0.1, 0.08, 0.06, 0.04, 0.03, 0.045, 0.06, 0.07, 0.08, 0.09, 0.1]
    tr["bound/mu"] = 0.05
    tr["band/mu"] = 0.03
    v = metrics.violation(tr, "mu", "lower")
    assert v.max_excursion == pytest.approx(0.02)
    assert v.time_past == pytest.approx(0.3)  # three samples below 0.05
    assert v.normalized == pytest.approx(0.02 / 0.03)
    assert v.initial == 0.0
    up = metrics.violation(tr, "mu", "upper")  # as an upper bound at 0.05: starts violated
    assert up.initial == pytest.approx(0.05)
    # measured from the first time it is within the bound (t = 0.3 s): 0.09 - 0.05 later
    assert up.max_excursion == pytest.approx(0.05)
    tr["obj/mu"] = [0.2, 0.1, 0.04, 0.04, 0.06, 0.04, 0.04, 0.04, 0.04, 0.04, 0.04]
    late = metrics.violation(tr, "mu", "upper")
    assert late.initial == pytest.approx(0.15)
    assert late.max_excursion == pytest.approx(0.01)  # the start is not blamed
    tr["obj/mu"] = 0.2
    never = metrics.violation(tr, "mu", "upper")
    assert never.max_excursion == pytest.approx(0.15) and never.time_past == pytest.approx(1.1)


def test_joint_stop_penetration():
    tr = _trace(n=3)
    for j in range(7):
        tr[f"q/q{j + 1}"] = 0.0
    tr.loc[1, "q/q4"] = 0.03
    lo, hi = -np.ones(7), np.ones(7)
    hi[3] = 0.01
    assert metrics.joint_stop_penetration(tr, lo, hi) == pytest.approx(0.02)


def test_reach_requires_staying_inside():
    tr = _trace(n=6, dt=1.0)
    tr["ee_pos_err"] = [0.5, 0.01, 0.05, 0.015, 0.01, 0.005]
    tr["ee_rot_err"] = [0.0] * 6
    r = metrics.reach(tr)
    assert r.success and r.time_to_reach == pytest.approx(3.0)
    tr.loc[5, "ee_pos_err"] = 0.03
    r2 = metrics.reach(tr)
    assert not r2.success and math.isnan(r2.time_to_reach)
    assert r2.min_pos_err == pytest.approx(0.01)


def test_vehicle_path_and_rotation():
    tr = _trace(n=3, dt=1.0)
    tr["pos/x"], tr["pos/y"], tr["pos/z"] = [0.0, 3.0, 3.0], [0.0, 4.0, 4.0], [0.0, 0.0, 1.0]
    tr["att/roll"], tr["att/pitch"] = 0.0, 0.0
    tr["att/yaw"] = [3.0, -3.0, -2.9]  # wraps through pi
    length, rot = metrics.vehicle_path(tr)
    assert length == pytest.approx(6.0)
    assert rot == pytest.approx((2 * math.pi - 6.0) + 0.1)


def test_perception_and_solve_time():
    tr = _trace(n=4)
    tr["in_cone"] = [True, True, False, True]
    tr["occluded"] = [False, True, False, False]
    tr["vision"] = ["ok", "ok", "outside", "ok"]
    tr["solve_ns"] = [1000, 2000, 3000, 4000]
    p = metrics.perception(tr)
    assert p["visible_fraction"] == pytest.approx(0.5)
    assert p["vision_ok"] == pytest.approx(0.75)
    s = metrics.solve_time(tr)
    assert s["solve_median_us"] == pytest.approx(2.5)
    assert s["solve_max_us"] == pytest.approx(4.0)


def test_fidelity_takes_the_worst_sampled_gap():
    tr = _trace(n=4)
    tr["fid/joint_limits"] = [0.0, np.nan, 1e-3, np.nan]
    tr["fid/ee"] = [np.nan, 0.2, np.nan, 0.1]
    f = metrics.fidelity(tr)
    assert f["fidelity_gap/ee"] == pytest.approx(0.2)
    assert f["fidelity_gap_max"] == pytest.approx(0.2)
