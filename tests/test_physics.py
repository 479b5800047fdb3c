"""Physics of the World against hand formulas: drag, current, buoyancy, servos."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenarios.disturbances import CurrentConfig
from scenarios.world import ArmServoConfig, VehicleServoConfig, World, WorldConfig

RHO = 1000.0  # water density of the scene [kg/m^3]
G = 9.81  # [m/s^2]
Q_HOME = np.array(WorldConfig().q_start)
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def _robot_bodies(world: World) -> list[int]:
    """Bodies of the robot (not the world, not the static object)."""
    m = world.model
    obj = m.body("object").id
    return [b for b in range(1, m.nbody) if b != obj]


def _box_drag(world: World, v_world: np.ndarray) -> np.ndarray:
    """Hand formula: quadratic drag 0.5 rho Cd A |v| v on each body's inertia box, Cd = 1.

    The equivalent box of a body of mass m and principal inertia (I1, I2, I3) has sides
    b_i = sqrt(6 (I_j + I_k - I_i) / m) (MuJoCo's inertia-box fluid model); each face of
    area b_j b_k drags against the velocity component along its normal.
    """
    m, d = world.model, world.data
    total = np.zeros(3)
    for b in _robot_bodies(world):
        mass, inertia = m.body_mass[b], m.body_inertia[b]
        box = np.sqrt(6.0 * (inertia[[1, 2, 0]] + inertia[[2, 0, 1]] - inertia) / mass)
        area = np.array([box[1] * box[2], box[0] * box[2], box[0] * box[1]])
        rot = d.ximat[b].reshape(3, 3)
        vl = rot.T @ v_world
        total += rot @ (-0.5 * RHO * 1.0 * area * np.abs(vl) * vl)
    return total


def test_hull_inertia_box_is_the_design_hull() -> None:
    world = World(WorldConfig.ideal())
    m = world.model
    b = m.body("vehicle").id
    inertia, mass = m.body_inertia[b], m.body_mass[b]
    box = np.sqrt(6.0 * (inertia[[1, 2, 0]] + inertia[[2, 0, 1]] - inertia) / mass)
    np.testing.assert_allclose(box, [1.5, 1.0, 1.0], rtol=1e-3)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_quadratic_drag_at_half_a_metre_per_second(axis: int) -> None:
    world = World(WorldConfig.ideal())
    twist = np.zeros(6)
    twist[axis] = 0.5
    world.set_state(Q_HOME, [2.0, 1.0, 3.0], LEVEL, v=twist)
    fluid = world.forces()["fluid"][0:3]
    expected = _box_drag(world, twist[0:3])
    # hull alone: 0.5 * 1000 * 1 * (1 x 1 m or 1.5 x 1 m) * 0.25 = 125 or 187.5 N
    assert abs(fluid[axis] - expected[axis]) <= 0.10 * abs(expected[axis])
    assert fluid[axis] < -100.0
    # quadratic: a quarter of it at half the speed (the Stokes term is negligible)
    world.set_state(Q_HOME, [2.0, 1.0, 3.0], LEVEL, v=twist / 2)
    quarter = world.forces()["fluid"][axis]
    assert quarter == pytest.approx(fluid[axis] / 4, rel=0.02)


def test_no_drag_when_drifting_with_the_current() -> None:
    current = CurrentConfig(enabled=True, mean_speed=0.3, direction=0.7, sigma=0.0)
    world = World(WorldConfig.ideal(current=current))
    c = world.truth().current
    assert np.linalg.norm(c) == pytest.approx(0.3)
    world.set_state(Q_HOME, [2.0, 1.0, 3.0], LEVEL, v=np.r_[c, 0.0, 0.0, 0.0])
    assert np.abs(world.forces()["fluid"]).max() < 1e-9
    world.set_state(Q_HOME, [2.0, 1.0, 3.0], LEVEL)  # at rest in the current: dragged along
    f = world.forces()["fluid"][0:3]
    expected = _box_drag(world, -c)  # the water flows past at c
    assert f @ c > 0.0
    np.testing.assert_allclose(f[0:2], expected[0:2], rtol=0.10)


def test_net_buoyancy_is_one_percent_of_the_weight() -> None:
    world = World(WorldConfig.ideal())
    masses = world.mass_summary()
    assert masses["mass"] == pytest.approx(170.0)
    assert masses["buoyancy_mass"] == pytest.approx(1.01 * 170.0)
    f = world.forces()
    net_down = f["passive"][2] - f["bias"][2]  # gravity + gravcomp along world z (down)
    assert net_down == pytest.approx(-0.01 * 170.0 * G, rel=1e-6)


def _static_moment(world: World, quat: np.ndarray) -> np.ndarray:
    """MuJoCo's gravity + buoyancy moment about the vehicle origin (body frame) [N m]."""
    world.set_state(Q_HOME, [2.0, 1.0, 3.0], quat)
    f = world.forces()
    return f["passive"][3:6] - f["bias"][3:6]


def _hand_moment(world: World, roll: float) -> np.ndarray:
    """Sum of r_i x F_i over the robot's bodies, vehicle frame, at roll ``roll`` [rad].

    F_i = m_i g (1 - gravcomp_i) along the world's down axis (weight at the centre of mass,
    gravcomp buoyancy at the same point), r_i the body's centre of mass in the vehicle frame
    (taken at zero roll: the arm rolls rigidly with the hull).
    """
    m = world.model
    world.set_state(Q_HOME, [2.0, 1.0, 3.0], LEVEL)
    p0, r0 = world.site_pose("vehicle_origin")
    down = np.array([0.0, math.sin(roll), math.cos(roll)])  # world z in the rolled frame
    moment = np.zeros(3)
    for b in _robot_bodies(world):
        r_i = r0.T @ (world.data.xipos[b] - p0)
        moment += np.cross(r_i, m.body_mass[b] * G * (1.0 - m.body_gravcomp[b]) * down)
    return moment


def test_vehicle_floats_level_in_the_home_posture() -> None:
    world = World(WorldConfig.ideal())
    assert np.abs(_static_moment(world, LEVEL)).max() < 1.0  # [N m], trim of uvms.xml


def test_restoring_moment_at_ten_degrees_of_roll() -> None:
    world = World(WorldConfig.ideal())
    roll = math.radians(10.0)
    quat = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    sim = _static_moment(world, quat)
    hand = _hand_moment(world, roll)
    # rough textbook figure: lift of the foam 0.15 m above the hull's centre of mass
    b_lift = (30.34 - 1.0) * 5 * G
    textbook = -(b_lift * 0.10 + 140 * G * 0.05) * math.sin(roll)
    assert sim[0] < 0.0  # rolled to starboard, the moment rolls it back to port
    assert sim[0] == pytest.approx(hand[0], rel=0.01)
    assert sim[0] == pytest.approx(textbook, rel=0.35)  # the hanging arm adds some
    assert sim[0] < -30.0


def _rigid_effective_mass(world: World, axis: int) -> float:
    """1 / (M6^-1)_kk: the 6x6 rigid-body inertia of the robot at the vehicle origin.

    Inertia of the whole robot (arm held rigid by its servos) about the vehicle origin in
    the vehicle frame, plus the added mass (80 kg on translation, 10 kg m^2 on rotation),
    inverted: a force at the origin also pitches the vehicle about its lower centre of mass,
    which lowers the mass the servo feels.
    """
    m, d = world.model, world.data
    p0, r0 = world.site_pose("vehicle_origin")
    m6 = np.zeros((6, 6))
    for b in _robot_bodies(world):
        mass = m.body_mass[b]
        c = r0.T @ (d.xipos[b] - p0)
        rb = r0.T @ d.ximat[b].reshape(3, 3)
        ic = rb @ np.diag(m.body_inertia[b]) @ rb.T
        cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        m6[0:3, 0:3] += mass * np.eye(3)
        m6[0:3, 3:6] += -mass * cx
        m6[3:6, 0:3] += mass * cx
        m6[3:6, 3:6] += ic - mass * cx @ cx
    servo = world.config.vehicle_servo
    m6[0:3, 0:3] += servo.added_mass * np.eye(3)
    m6[3:6, 3:6] += np.diag(servo.added_inertia)
    return float(1.0 / np.linalg.inv(m6)[axis, axis])


@pytest.mark.parametrize("k", [0, 1, 3], ids=["surge", "sway", "yaw"])
def test_vehicle_servo_step_response_time_constant(k: int) -> None:
    cfg = WorldConfig.ideal(vehicle_servo=VehicleServoConfig(ki_over_kv=0.0))
    world = World(cfg)
    axis = world.vehicle_dofs[k]
    kv = float(world.model.actuator(("surge", "sway", "heave", "yaw")[k]).gainprm[0])
    tau = _rigid_effective_mass(world, axis) / kv
    v = np.zeros(4)
    v[k] = 0.02  # small step: drag (about 0.2 N) is negligible against kv * v
    t, y = [0.0], [0.0]
    for i in range(300):
        world.step(np.zeros(7), v if i == 0 else None)
        t.append(world.time)
        y.append(world.truth().v[axis])
    y_ss = y[-1]
    assert y_ss == pytest.approx(0.02, rel=0.05)
    t63 = float(np.interp(0.632 * y_ss, y, t))
    assert t63 == pytest.approx(tau, rel=0.15)
    # the design figure m_eff / kv with m_eff = mass + added mass (0.5 s for surge)
    if k == 0:
        assert (170.0 + 80.0) / kv == pytest.approx(0.5)
        assert 0.3 < t63 < 0.55


def test_integral_term_removes_steady_state_error_under_current() -> None:
    current = CurrentConfig(enabled=True, mean_speed=0.2, direction=0.0, sigma=0.0)
    errors = {}
    for ki in (0.0, 1.0):
        cfg = WorldConfig.ideal(current=current, vehicle_servo=VehicleServoConfig(ki_over_kv=ki))
        world = World(cfg)
        cmd = np.array([0.05, 0.0, 0.0, 0.0])
        for i in range(2000):  # 20 s
            world.step(np.zeros(7), cmd if i == 0 else None)
        errors[ki] = np.abs(world.truth().v[list(world.vehicle_dofs)] - cmd)
    assert errors[0.0][0] > 0.01  # P only: the drag of the current pushes it along
    assert errors[0.0][2] > 0.02  # and the net buoyancy lifts it
    assert errors[1.0].max() < 2e-3


def test_thrust_saturation_limits_the_servo_force() -> None:
    world = World(WorldConfig.ideal())
    world.step(np.zeros(7), np.array([5.0, 0.0, 0.0, 0.0]))
    assert world.forces()["vehicle_actuator_force"][0] == pytest.approx(300.0)


def test_joint_servos_track_a_constant_velocity() -> None:
    world = World(WorldConfig.ideal())
    qdot = np.array([0.1, -0.05, 0.08, 0.05, -0.1, 0.07, 0.2])
    for _ in range(50):  # 0.5 s: the integral term removes the load error in about 0.1 s
        world.step(qdot, np.zeros(4))
    q0 = world.truth().q.copy()
    for _ in range(50):
        world.step(qdot, np.zeros(4))
    truth = world.truth()
    np.testing.assert_allclose(truth.qdot, qdot, rtol=0.02, atol=1e-3)
    np.testing.assert_allclose(truth.q - q0, qdot * 0.5, rtol=0.02, atol=5e-4)


def test_p_only_arm_servo_has_the_load_error_the_integral_removes() -> None:
    world = World(WorldConfig.ideal(arm_servo=ArmServoConfig(ki_over_kv=0.0)))
    for _ in range(50):
        world.step(np.zeros(7), np.zeros(4))
    # the shoulder (q2) sags under the arm's net weight: error = load / kv
    assert abs(world.truth().qdot[1]) > 0.01
