"""RobotKinematics (pinocchio) against MuJoCo on the same robot file."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from scenarios.robot import MODEL_PATH, SITES, RobotKinematics, quat_to_rotation

TOL = 1e-9


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    return model, mujoco.MjData(model)


def _random_state(rng: np.random.Generator, kin: RobotKinematics):
    pos = rng.uniform(-5.0, 5.0, 3)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    q = rng.uniform(kin.q_lower, kin.q_upper)
    return pos, quat, q


def _mj_site(model, data, name):
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, sid)
    return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy(), jacp, jacr


def test_mujoco_free_joint_velocity_is_world_linear_body_angular(mj) -> None:
    model, _ = mj
    rng = np.random.default_rng(3)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    qpos = np.r_[1.0, 2.0, 3.0, quat, np.zeros(7)]
    rot = quat_to_rotation(quat)
    dt = 1e-7
    for k in range(3):
        qvel = np.zeros(model.nv)
        qvel[3 + k] = 1.0  # angular component k
        qp = qpos.copy()
        mujoco.mj_integratePos(model, qp, qvel, dt)
        rot_new = quat_to_rotation(qp[3:7])
        omega_body = pin.log3(rot.T @ rot_new) / dt
        np.testing.assert_allclose(omega_body, np.eye(3)[k], atol=1e-6)
        qvel = np.zeros(model.nv)
        qvel[k] = 1.0  # linear component k
        qp = qpos.copy()
        mujoco.mj_integratePos(model, qp, qvel, dt)
        np.testing.assert_allclose((qp[:3] - qpos[:3]) / dt, np.eye(3)[k], atol=1e-6)


@pytest.mark.parametrize("variant", ["4dof", "6dof"])
def test_sites_and_jacobians_match_mujoco(mj, variant: str) -> None:
    """Positions, orientations and Jacobians of every site, 120 random configurations."""
    model, data = mj
    kin = RobotKinematics(variant)
    rng = np.random.default_rng(0)
    cols = kin.columns
    for _ in range(120):
        pos, quat, q = _random_state(rng, kin)
        data.qpos[:] = np.r_[pos, quat, q]
        mujoco.mj_forward(model, data)
        kin.update(q, quat)
        rot = quat_to_rotation(quat)
        np.testing.assert_allclose(kin.k0, rot.T @ [0.0, 0.0, 1.0], atol=1e-12)
        for name in SITES:
            xpos, xmat, jacp, jacr = _mj_site(model, data, name)
            np.testing.assert_allclose(pos + rot @ kin.site_position(name), xpos, atol=TOL)
            np.testing.assert_allclose(rot @ kin.site_rotation(name), xmat, atol=TOL)
            # MuJoCo qvel = [R v_body, w_body, qdot]; ours y-full = [v_body, w_body, qdot],
            # site velocity in the world; ours in the vehicle frame.
            conv = np.eye(model.nv)
            conv[:3, :3] = rot
            jac_mj = np.vstack([rot.T @ jacp @ conv, rot.T @ jacr @ conv])
            np.testing.assert_allclose(kin.site_jacobian_full(name), jac_mj, atol=TOL)
            np.testing.assert_allclose(kin.site_jacobian(name), jac_mj[:, cols], atol=TOL)
            np.testing.assert_allclose(kin.arm_jacobian(name), jac_mj[:, 6:], atol=TOL)


def test_pinocchio_at_the_full_pose_matches_mujoco(mj) -> None:
    """Quaternion (w,x,y,z) -> (x,y,z,w) and the free-flyer body twist, at the true pose."""
    model, data = mj
    kin = RobotKinematics("6dof")
    pm, pd = kin.model, kin.model.createData()
    rng = np.random.default_rng(1)
    for _ in range(100):
        pos, quat, q = _random_state(rng, kin)
        data.qpos[:] = np.r_[pos, quat, q]
        mujoco.mj_forward(model, data)
        qp = np.r_[pos, quat[1:], quat[0], q]
        pin.computeJointJacobians(pm, pd, qp)
        pin.updateFramePlacements(pm, pd)
        rot = quat_to_rotation(quat)
        conv = np.eye(model.nv)
        conv[:3, :3] = rot
        for name in SITES:
            xpos, xmat, jacp, jacr = _mj_site(model, data, name)
            fid = pm.getFrameId(name)
            np.testing.assert_allclose(pd.oMf[fid].translation, xpos, atol=TOL)
            np.testing.assert_allclose(pd.oMf[fid].rotation, xmat, atol=TOL)
            jac = pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(jac, np.vstack([jacp @ conv, jacr @ conv]), atol=TOL)


def test_joint_ranges_come_from_the_robot_file(mj) -> None:
    model, _ = mj
    kin = RobotKinematics()
    np.testing.assert_allclose(kin.q_lower, model.jnt_range[1:, 0])
    np.testing.assert_allclose(kin.q_upper, model.jnt_range[1:, 1])


def test_arm_jacobian_derivative_matches_finite_differences() -> None:
    kin = RobotKinematics()
    rng = np.random.default_rng(2)
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(10):
        q = rng.uniform(kin.q_lower, kin.q_upper)
        kin.update(q, ident)
        dj = kin.arm_jacobian_derivative("ee")
        for i in range(7):
            e = np.zeros(7)
            e[i] = 1e-6
            kin.update(q + e, ident)
            jp = kin.arm_jacobian("ee")
            kin.update(q - e, ident)
            jm = kin.arm_jacobian("ee")
            np.testing.assert_allclose((jp - jm) / 2e-6, dj[i], atol=1e-8)


def test_manipulability_value_and_exact_gradient() -> None:
    kin = RobotKinematics()
    rng = np.random.default_rng(4)
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(20):
        q = rng.uniform(kin.q_lower, kin.q_upper)
        kin.update(q, ident)
        ja = kin.arm_jacobian()
        mu, grad = kin.manipulability()
        assert mu == pytest.approx(np.sqrt(np.linalg.det(ja @ ja.T)), rel=1e-9, abs=1e-12)
        dj = kin.arm_jacobian_derivative()
        ref = mu * np.einsum("ab,iab->i", np.linalg.solve(ja @ ja.T, ja), dj)
        np.testing.assert_allclose(grad, ref, atol=1e-8)


def test_manipulability_is_finite_at_a_singular_posture() -> None:
    kin = RobotKinematics()
    kin.update(np.zeros(7), np.array([1.0, 0, 0, 0]))  # q = 0: arm stretched, singular
    mu, grad = kin.manipulability()
    assert mu < 1e-9
    assert np.isfinite(grad).all()


def test_bad_variant_and_quaternion() -> None:
    with pytest.raises(ValueError, match="4dof"):
        RobotKinematics("5dof")
    kin = RobotKinematics()
    with pytest.raises(ValueError, match="quaternion"):
        kin.update(np.zeros(7), np.zeros(4))
