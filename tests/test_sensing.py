"""Sensors of the World: occlusion, view cone, dropouts, odometry, navigation, encoders."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenarios.disturbances import CurrentConfig, TrackingErrorConfig
from scenarios.sensors import EncoderConfig, NavigationConfig, VisionConfig, mat_to_quat
from scenarios.state import VISION_STATES
from scenarios.world import World, WorldConfig

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
Q_HOME = np.array(WorldConfig().q_start)
Q_STRAIGHT = np.zeros(7)  # arm hanging straight down under the bow
# vehicle placed so that the camera-to-box line of sight crosses the straight arm's link 4
OCCLUDING_POSE = np.array([2.148, 2.29, 2.25])


def _clean_vision(**changes: object) -> VisionConfig:
    base: dict[str, object] = {
        "position_sigma": 0.0,
        "rotation_sigma": 0.0,
        "dropout_probability": 0.0,
    }
    base.update(changes)
    return VisionConfig(**base)  # type: ignore[arg-type]


def _world(vision: VisionConfig, **changes: object) -> World:
    return World(WorldConfig.ideal(vision=vision, **changes))


def _segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """Smallest distance between segments p0-p1 and q0-q1 (p sampled finely, q exact)."""
    a = p0 + np.linspace(0.0, 1.0, 2001)[:, None] * (p1 - p0)
    d = q1 - q0
    t = np.clip(((a - q0) @ d) / (d @ d), 0.0, 1.0)[:, None]
    return float(np.linalg.norm(a - (q0 + t * d), axis=1).min())


def test_occlusion_detected_when_the_arm_is_between_camera_and_box() -> None:
    world = _world(_clean_vision(occlusion_blocks=True))
    assert world.estimate().vision == "ok"  # clear view at the start
    held = world.estimate().object_position
    world.set_state(Q_STRAIGHT, OCCLUDING_POSE, LEVEL)
    # independent geometry: the sight line passes within link 4's radius (0.04 m) of its axis
    cam, _ = world.site_pose("camera")
    box, _ = world.site_pose("object")
    elbow, _ = world.site_pose("elbow")
    wrist, _ = world.site_pose("wrist")
    assert _segment_distance(cam, box, elbow, wrist) < 0.02
    truth = world.truth()
    assert truth.in_cone and truth.occluded
    est = world.estimate()
    assert est.vision == "occluded"
    np.testing.assert_array_equal(est.object_position, held)  # "hold": last sample kept
    assert world.true_estimate().vision == "occluded"
    # arm folded back into its home posture at the same place: the view is clear again
    world.set_state(Q_HOME, OCCLUDING_POSE, LEVEL)
    assert not world.truth().occluded
    assert world.estimate().vision == "ok"
    np.testing.assert_allclose(
        world.estimate().object_position, world.true_estimate().object_position, atol=1e-12
    )


def test_occlusion_does_not_block_the_pool_estimator() -> None:
    world = _world(_clean_vision(occlusion_blocks=False))
    world.set_state(Q_STRAIGHT, OCCLUDING_POSE, LEVEL)
    assert world.truth().occluded
    assert world.estimate().vision == "ok"


def _object_at_angle(world: World, angle: float) -> np.ndarray:
    """World position of a box 1.3 m below the camera, ``angle`` [rad] off its axis (aft)."""
    cam, rot = world.site_pose("camera")
    direction = rot @ np.array([-math.sin(angle), 0.0, math.cos(angle)])
    return cam + 1.3 / math.cos(angle) * direction


@pytest.mark.parametrize(
    ("angle_deg", "expected"), [(35.0, "ok"), (39.0, "ok"), (41.0, "outside"), (60.0, "outside")]
)
def test_object_lost_outside_the_view_cone(angle_deg: float, expected: str) -> None:
    world = _world(_clean_vision(half_angle=math.radians(40.0)))
    start = np.array(world.config.vehicle_start)
    obj = _object_at_angle(world, math.radians(angle_deg))
    world.set_state(Q_HOME, start, LEVEL, object_position=obj)
    truth = world.truth()
    assert truth.in_cone == (expected == "ok")
    assert not truth.occluded
    assert world.estimate().vision == expected
    assert world.vision_outcome == expected


def test_object_never_seen_reports_none_and_the_prior() -> None:
    far = (2.15 + 3.0, 1.0, 4.75)  # 3 m ahead at the floor: about 66 deg off the axis
    world = World(WorldConfig.ideal(vision=_clean_vision(), object_position=far))
    est = world.estimate()
    assert est.vision == "none"
    assert est.vision_age == math.inf
    assert world.vision_outcome == "outside"
    np.testing.assert_allclose(
        est.object_position, world.true_estimate().object_position, atol=1e-12
    )


@pytest.mark.parametrize("p", [0.0, 0.3])
def test_dropouts_follow_the_configured_rate(p: float) -> None:
    vision = VisionConfig(dropout_probability=p)
    world = World(WorldConfig.ideal(vision=vision, vision_rate=100.0), seed=3)
    n, drops, statuses = 2000, 0, set()
    for _ in range(n):
        world.step(np.zeros(7), np.zeros(4))
        drops += world.vision_outcome == "dropout"
        statuses.add(world.estimate().vision)
    assert statuses <= {"ok", "dropout"}
    # binomial: std sqrt(p (1 - p) / n) = 0.010 at p = 0.3; 4 std tolerance
    assert drops / n == pytest.approx(p, abs=0.04)
    if p > 0:
        assert "dropout" in statuses


def _moving_run(vision: VisionConfig, navigation: NavigationConfig, seconds: float = 6.0):
    cfg = WorldConfig(
        vision=vision,
        navigation=navigation,
        current=CurrentConfig(),
        tracking=TrackingErrorConfig(),
    )
    world = World(cfg, seed=5)
    qdot = np.array([0.05, -0.03, 0.04, 0.03, -0.05, 0.02, 0.1])
    v = np.array([0.15, 0.05, 0.03, 0.12])
    nav_every = round(cfg.arm_rate / cfg.nav_rate)
    for k in range(round(seconds / world.arm_dt)):
        world.step(qdot, v if world.is_vehicle_tick() else None)
        yield world, (k + 1) % nav_every == 0


def test_odometry_propagation_is_exact_with_noise_off() -> None:
    vision = _clean_vision(dropout_probability=0.6, on_loss="odometry")
    compared = accepted = 0
    moved = 0.0
    for world, nav_tick in _moving_run(vision, NavigationConfig(ideal=True)):
        est, true = world.estimate(), world.true_estimate()
        assert est.vision in VISION_STATES
        if est.vision == "odometry" and nav_tick:
            compared += 1
            moved = max(moved, est.vision_age)
            np.testing.assert_allclose(est.object_position, true.object_position, atol=1e-9)
            np.testing.assert_allclose(est.object_rotation, true.object_rotation, atol=1e-9)
        if est.vision == "ok" and est.vision_age == 0.0:
            accepted += 1  # a fresh noise-free sample: camera mount composed exactly
            np.testing.assert_allclose(est.object_position, true.object_position, atol=1e-12)
    assert compared >= 10 and accepted >= 2
    assert moved >= 0.5  # propagated over at least one vision period


def test_odometry_with_noise_drifts_slowly_and_hold_does_not_follow() -> None:
    vision = _clean_vision(dropout_probability=0.6, on_loss="odometry")
    worst = 0.0
    for world, _ in _moving_run(vision, NavigationConfig()):
        est = world.estimate()
        if est.vision == "odometry":
            err = np.linalg.norm(est.object_position - world.true_estimate().object_position)
            worst = max(worst, float(err))
    assert 0.0 < worst < 0.05
    # hold: while lost the estimate is the last sample, so it lags the moving vehicle
    lag = 0.0
    for world, _ in _moving_run(_clean_vision(dropout_probability=0.6), NavigationConfig()):
        est = world.estimate()
        if est.vision == "dropout":
            err = np.linalg.norm(est.object_position - world.true_estimate().object_position)
            lag = max(lag, float(err))
    assert lag > 0.05


def test_vision_noise_has_the_configured_size() -> None:
    vision = VisionConfig(dropout_probability=0.0, position_sigma=0.01)
    world = World(WorldConfig.ideal(vision=vision, vision_rate=100.0), seed=2)
    errors = []
    for _ in range(400):
        world.step(np.zeros(7), np.zeros(4))
        est, true = world.estimate(), world.true_estimate()
        errors.append(est.object_position - true.object_position)
    std = np.std(np.array(errors), axis=0)
    np.testing.assert_allclose(std, 0.01, rtol=0.2)


def test_navigation_is_noisy_held_and_ideal_on_request() -> None:
    world = World(WorldConfig(navigation=NavigationConfig(position_sigma=0.02)), seed=4)
    errs, prev = [], world.estimate()
    for k in range(1, 401):
        world.step(np.zeros(7), np.zeros(4) if world.is_vehicle_tick() else None)
        est = world.estimate()
        if k % 10:  # between navigation samples (10 Hz) the estimate is held
            np.testing.assert_array_equal(est.vehicle_position, prev.vehicle_position)
            np.testing.assert_array_equal(est.v, prev.v)
        else:
            errs.append(est.vehicle_position - world.truth().vehicle_position)
        prev = est
    assert np.std(np.array(errs)) == pytest.approx(0.02, rel=0.25)
    ideal = World(WorldConfig(navigation=NavigationConfig(ideal=True)), seed=4)
    for _ in range(30):
        ideal.step(np.zeros(7), np.zeros(4))
    est, truth = ideal.estimate(), ideal.truth()
    np.testing.assert_array_equal(est.vehicle_position, truth.vehicle_position)
    np.testing.assert_allclose(est.v, truth.v, atol=0)
    rot = ideal.site_pose("vehicle_origin")[1]
    np.testing.assert_allclose(np.abs(est.vehicle_quat), np.abs(mat_to_quat(rot)), atol=1e-12)


def test_encoders_ideal_by_default_and_quantized_on_request() -> None:
    world = World(WorldConfig())
    world.step(np.full(7, 0.1), np.zeros(4))
    np.testing.assert_array_equal(world.estimate().q, world.truth().q)
    res = 2 * math.pi / 2**12
    world = World(WorldConfig(encoders=EncoderConfig(resolution=res)))
    world.step(np.full(7, 0.1), np.zeros(4))
    q = world.estimate().q
    np.testing.assert_allclose(q / res, np.round(q / res), atol=1e-9)
    assert np.abs(q - world.truth().q).max() <= res / 2 + 1e-12
