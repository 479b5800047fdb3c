"""World API: configuration errors, placement, timing, commands, determinism, warnings."""

from __future__ import annotations

import copy
import math
import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from scenarios.config_fields import markdown_fields
from scenarios.demo import main as demo_main
from scenarios.demo import run_demo
from scenarios.disturbances import CurrentConfig, GaussMarkov, TrackingErrorConfig
from scenarios.sensors import NavigationConfig, VisionConfig, quat_to_mat
from scenarios.world import (
    VARIANTS,
    ArmServoConfig,
    VehicleServoConfig,
    World,
    WorldConfig,
    WorldConfigError,
)
from scenarios.world_config import world_fields
from scenarios.world_sensing import consecutive_index

# --- configuration errors ------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"variant": "5dof"}, "variant = '5dof' is not valid; valid: ['4dof', '6dof']"),
        ({"integrator": "rk5"}, "valid: ['implicitfast', 'euler']"),
        ({"arm_rate": 0.0}, "arm_rate = 0.0 is out of range: must be in [10, 1000] Hz"),
        ({"arm_rate": 1e9}, "arm_rate = 1000000000.0 is out of range"),
        ({"vision_rate": -2.0}, "vision_rate = -2.0 is out of range: must be in [0.1, 1000] Hz"),
        ({"physics_dt": float("nan")}, "physics_dt = nan is not a finite number"),
        ({"physics_dt": "fast"}, "physics_dt = 'fast' is not a number"),
        ({"physics_dt": True}, "physics_dt = True is not a number"),
        ({"arm_rate": 30.0}, "not an integer multiple of physics_dt"),
        ({"physics_dt": 0.003}, "valid arm rates are"),
        ({"vehicle_rate": 30.0}, "vehicle_rate = 30 Hz: its period must be an integer"),
        ({"vision_rate": 3.0}, "valid rates are arm_rate/k"),
        ({"nav_rate": 200.0}, "nav_rate = 200 Hz"),
        ({"q_start": (0.0, 1.0)}, "q_start = (0.0, 1.0) has 2 values: must be 7 numbers"),
        ({"q_start": (0.0,) * 6 + (4.0,)}, "q_start[6] = 4.0 is out of range: must be in"),
        ({"vehicle_start": (1.0, "a", 2.0)}, "vehicle_start[1] = 'a' is not a number"),
        ({"vehicle_start": (50.0, 1.0, 3.0)}, "vehicle_start[0] = 50.0 is out of range"),
        ({"object_position": (2.5, 2.0, 3.0)}, "object_position[2] = 3.0 is out of range"),
        (
            {"object_position": (2.2, 1.1, 4.75), "vehicle_start": (2.15, 1.0, 4.2)},
            "is inside the vehicle",
        ),
        ({"object_yaw": math.inf}, "object_yaw = inf is not a finite number"),
        ({"arm_servo": ArmServoConfig(ki_over_kv=250.0)}, "valid: 0 <= ki_over_kv < 2 arm_rate"),
        ({"vision": "ideal"}, "vision must be a VisionConfig, got str"),
        ({"model_dir": 3}, "model_dir = 3 is not a path"),
    ],
)
def test_bad_world_config_is_rejected_with_the_valid_options(
    changes: dict[str, object], message: str
) -> None:
    with pytest.raises(WorldConfigError) as info:
        WorldConfig(**changes)  # type: ignore[arg-type]
    assert message in str(info.value)
    assert isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("factory", "message"),
    [
        (lambda: VisionConfig(on_loss="pray"), "valid: ['hold', 'odometry']"),
        (lambda: VisionConfig(dropout_probability=1.5), "must be in [0, 1]"),
        (lambda: VisionConfig(half_angle=2.0), "must be in (0, pi/2] rad"),
        (lambda: VisionConfig(half_angle=0.0), "vision.half_angle = 0.0 is out of range"),
        (lambda: VisionConfig(ideal=1), "vision.ideal = 1 is not true or false"),  # type: ignore[arg-type]
        (
            lambda: CurrentConfig(tau=0.0),
            "current.tau = 0.0 is out of range: must be in (0, 3600] s",
        ),
        (
            lambda: CurrentConfig(mean_speed=2.0),
            "current.mean_speed = 2.0 is out of range: must be in [0, 1] m/s",
        ),
        (lambda: CurrentConfig(sigma=-0.1), "current.sigma = -0.1 is out of range"),
        (lambda: CurrentConfig(direction=math.nan), "current.direction = nan is not a finite"),
        (lambda: TrackingErrorConfig(noise_tau=-1.0), "tracking.noise_tau"),
        (lambda: NavigationConfig(gyro_sigma=-1.0), "navigation.gyro_sigma"),
        (lambda: VehicleServoConfig(added_inertia=(1.0, 2.0)), "has 2 values: must be 3"),  # type: ignore[arg-type]
        (lambda: VehicleServoConfig(ki_over_kv=-1.0), "vehicle_servo.ki_over_kv"),
    ],
)
def test_bad_sub_config_is_rejected(factory: object, message: str) -> None:
    with pytest.raises(WorldConfigError) as info:
        factory()  # type: ignore[operator]
    assert message in str(info.value)


def test_config_errors_carry_the_field_for_dotted_paths() -> None:
    with pytest.raises(WorldConfigError) as info:
        CurrentConfig(mean_speed=2.0)
    assert info.value.field == "mean_speed"  # type: ignore[attr-defined]
    assert info.value.detail.startswith("= 2.0 is out of range")  # type: ignore[attr-defined]


def test_every_world_field_declares_its_range_unit_and_doc() -> None:
    rows = world_fields()
    paths = [r.path for r in rows]
    assert (
        "current.mean_speed" in paths
        and "vision_rate" in paths
        and "arm_servo.windup_limit" in paths
    )
    for r in rows:
        assert r.doc, r.path
        if r.kind in ("number", "vector"):
            assert r.unit, r.path
            for i in range(max(1, r.spec.length)):
                lo, hi = r.spec.bounds(i)
                assert math.isfinite(lo) and math.isfinite(hi) and lo < hi, r.path
    by_path = {r.path: r for r in rows}
    # the documented ranges of the scenario catalog, now in one place
    for path, lo, hi in [
        ("current.mean_speed", 0.0, 1.0),
        ("current.sigma", 0.0, 0.5),
        ("vision_rate", 0.1, 1000.0),
        ("arm_rate", 10.0, 1000.0),
        ("vehicle_rate", 1.0, 1000.0),
    ]:
        assert by_path[path].spec.bounds() == (lo, hi), path
    table = markdown_fields(WorldConfig)
    assert "| `current.mean_speed` | `0.1` | in [0, 1] | m/s |" in table


def test_ints_and_lists_are_normalized_to_floats_and_tuples() -> None:
    cfg = WorldConfig(arm_rate=100, q_start=[0, 1.26, 0, -1.25, 0, 0.09, 0])  # type: ignore[arg-type]
    assert isinstance(cfg.arm_rate, float)
    assert cfg.q_start == (0.0, 1.26, 0.0, -1.25, 0.0, 0.09, 0.0)
    assert all(isinstance(x, float) for x in cfg.q_start)


def test_periods_that_are_multiples_are_accepted() -> None:
    cfg = WorldConfig(
        physics_dt=0.005, arm_rate=50.0, vehicle_rate=5.0, encoder_rate=50.0, vision_rate=2.5
    )
    assert cfg.substeps == 4 and cfg.every(cfg.vehicle_rate) == 10
    assert cfg.every(cfg.vision_rate) == 20
    # one physics step for every control rate of the continuity sweep (50 to 400 Hz)
    for rate in (50.0, 100.0, 200.0, 400.0):
        WorldConfig(physics_dt=0.0025, arm_rate=rate, encoder_rate=rate)


def test_missing_model_file_names_the_expected_files(tmp_path: Path) -> None:
    with pytest.raises(WorldConfigError) as info:
        World(WorldConfig(model_dir=str(tmp_path)))
    msg = str(info.value)
    assert "scene_4dof.xml" in msg and "not found" in msg and "['4dof', '6dof']" in msg


def test_malformed_model_file_is_rejected(tmp_path: Path) -> None:
    (tmp_path / "scene_4dof.xml").write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(WorldConfigError, match="could not be compiled"):
        World(WorldConfig(model_dir=str(tmp_path)))


def test_model_without_the_required_names_is_rejected(tmp_path: Path) -> None:
    (tmp_path / "scene_6dof.xml").write_text(
        "<mujoco><worldbody><body name='vehicle'><freejoint name='vehicle'/>"
        "<geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(WorldConfigError, match="no body named 'object'"):
        World(WorldConfig(variant="6dof", model_dir=str(tmp_path)))


def test_step_rejects_commands_of_the_wrong_shape() -> None:
    world = World(WorldConfig.ideal())
    with pytest.raises(ValueError, match="qdot_cmd must be 7"):
        world.step(np.zeros(6))
    with pytest.raises(ValueError, match=r"\['surge', 'sway', 'heave', 'yaw'\]"):
        world.step(np.zeros(7), np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        world.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match=r"not a site; available: .*camera"):
        world.site_pose("periscope")


def test_step_rejects_infinite_commands() -> None:
    world = World(WorldConfig.ideal())
    with pytest.raises(ValueError, match="finite"):
        world.step(np.r_[np.zeros(6), np.inf])
    with pytest.raises(ValueError, match="finite body-twist"):
        world.step(np.zeros(7), np.r_[np.zeros(3), -np.inf])
    world.step(np.full(7, 1e-300), np.zeros(world.n_vehicle))  # tiny but finite: accepted


def test_step_rejects_complex_commands() -> None:
    # numpy's float conversion drops the imaginary part with only a warning
    world = World(WorldConfig.ideal())
    with pytest.raises(ValueError, match="qdot_cmd must be real"):
        world.step(np.r_[np.zeros(6), 1j])
    with pytest.raises(ValueError, match="v_cmd must be real"):
        world.step(np.zeros(7), np.zeros(world.n_vehicle, dtype=complex))


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_truth_reads_the_current_mujoco_state_after_reset_set_state_and_steps(
    variant: str,
) -> None:
    """The World reads MjData through views made once (``_bind_views``): every read must
    follow MuJoCo's in-place updates (steps, reset, set_state), as a fresh read would."""
    world = World(replace(WorldConfig(), variant=variant), seed=3)
    d = world.data

    def check() -> None:
        t = world.truth()
        q = d.qpos[3:7] / np.linalg.norm(d.qpos[3:7])
        r = d.xmat[world._vehicle_body].reshape(3, 3)
        assert np.array_equal(t.q, d.qpos[world._arm_qpos])
        assert np.array_equal(t.qdot, d.qvel[world._arm_dof])
        assert np.array_equal(t.vehicle_quat, q) and np.array_equal(t.vehicle_position, d.qpos[:3])
        assert np.array_equal(t.v, np.r_[r.T @ d.qvel[0:3], d.qvel[3:6]])
        assert np.array_equal(t.ee_position, d.site_xpos[world._ee_site])
        assert np.array_equal(t.object_rotation, d.xmat[world._object_body].reshape(3, 3))
        assert np.array_equal(world.model.opt.wind, world._current.value)

    rng = np.random.default_rng(0)
    for _ in range(3):
        for _ in range(12):
            world.step(0.2 * rng.standard_normal(7), 0.1 * rng.standard_normal(world.n_vehicle))
        check()
        world.reset(seed=int(rng.integers(100)))
        check()
        world.set_state(0.3 * rng.standard_normal(7), [1.0, 0.5, 4.0], [1.0, 0.1, 0.0, 0.2])
        check()


def test_a_copied_or_unpickled_world_steps_on_its_own_state() -> None:
    """Copies (``copy.deepcopy``, pickle) rebind the MjData views to their own MjData: the
    copy and the original step alike, and stepping one leaves the other as it was."""
    world = World(WorldConfig(), seed=4)
    for _ in range(20):
        world.step(np.full(7, 0.05), np.full(world.n_vehicle, 0.02))
    copies = [copy.deepcopy(world), pickle.loads(pickle.dumps(world))]
    before = world.truth().q.copy()
    for c in copies:
        for _ in range(15):
            c.step(np.full(7, 0.1), np.full(c.n_vehicle, 0.03))
    assert np.array_equal(world.truth().q, before)  # the copies' steps left it alone
    for _ in range(15):
        world.step(np.full(7, 0.1), np.full(world.n_vehicle, 0.03))
    for c in copies:
        t, tc = world.truth(), c.truth()
        assert np.array_equal(t.q, tc.q) and np.array_equal(t.v, tc.v)
        assert np.array_equal(t.ee_position, tc.ee_position) and t.time == tc.time
        assert np.shares_memory(c._qpos, c.data.qpos) and c._monitor._data is c.data
        assert np.shares_memory(c._wind, c.model.opt.wind)


def test_consecutive_indices_become_slices_and_others_stay_index_arrays() -> None:
    a = np.arange(10.0) * 1.5
    for idx in ([3, 4, 5], [0], [2, 4, 5], [5, 4, 3], np.array([7, 8, 9])):
        ix = consecutive_index(np.asarray(idx))
        assert np.array_equal(a[ix], a[np.asarray(idx)])
        assert isinstance(ix, slice) == (list(np.asarray(idx)) in ([3, 4, 5], [0], [7, 8, 9]))


# --- construction and placement -------------------------------------------------------


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_variants_expose_their_actuated_twist_components(variant: str) -> None:
    world = World(WorldConfig.ideal(variant=variant))
    assert world.vehicle_dofs == VARIANTS[variant]
    assert world.n_vehicle == len(VARIANTS[variant]) == (4 if variant == "4dof" else 6)
    assert world.arm_dt == pytest.approx(0.01) and world.vehicle_dt == pytest.approx(0.1)
    assert world.model.opt.timestep == pytest.approx(0.002)
    world.step(np.zeros(7), np.zeros(world.n_vehicle))


def test_start_pose_object_placement_and_added_mass_change_the_model() -> None:
    cfg = WorldConfig.ideal(
        vehicle_start=(1.0, 2.0, 2.5),
        vehicle_rpy=(0.1, -0.05, 0.7),
        q_start=(0.1, 1.0, 0.2, -1.0, 0.1, 0.2, 0.3),
        object_position=(3.0, 1.5, 4.75),
        object_yaw=0.4,
        vehicle_servo=VehicleServoConfig(added_mass=60.0, added_inertia=(5.0, 6.0, 7.0)),
    )
    world = World(cfg)
    truth = world.truth()
    np.testing.assert_allclose(truth.vehicle_position, [1.0, 2.0, 2.5])
    np.testing.assert_allclose(truth.q, cfg.q_start)
    r = quat_to_mat(truth.vehicle_quat)
    assert math.atan2(r[1, 0], r[0, 0]) == pytest.approx(0.7)  # yaw of R = Rz Ry Rx
    assert math.asin(-r[2, 0]) == pytest.approx(-0.05)
    assert math.atan2(r[2, 1], r[2, 2]) == pytest.approx(0.1)
    np.testing.assert_allclose(truth.object_position, [3.0, 1.5, 4.75])
    ro = truth.object_rotation
    assert math.atan2(ro[1, 0], ro[0, 0]) == pytest.approx(0.4)
    grasp, _ = world.site_pose("grasp")
    np.testing.assert_allclose(grasp, [3.0, 1.5, 4.75 - 0.125])
    floor = world.model.geom("seafloor")
    assert floor.pos[2] == pytest.approx(4.815)
    np.testing.assert_allclose(world.model.dof_armature[0:6], [60, 60, 60, 5, 6, 7])
    # one MjModel per world: another world is untouched
    other = World(WorldConfig.ideal())
    np.testing.assert_allclose(other.model.dof_armature[0:6], [80, 80, 80, 10, 10, 10])


def test_joint_limits_are_the_physical_stops_of_the_model() -> None:
    lower, upper = World(WorldConfig.ideal()).joint_limits()
    np.testing.assert_allclose(lower, [-2.9, -1.6, -2.9, -2.95, -2.9, -1.65, -2.8])
    np.testing.assert_allclose(upper, [2.9, 1.65, 2.9, 0.01, 2.9, 1.25, 2.8])


def test_set_state_places_the_robot_and_the_object() -> None:
    world = World(WorldConfig.ideal())
    yaw = 0.3
    quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    q = np.array([0.2, 1.0, -0.1, -1.0, 0.3, 0.2, -0.4])
    world.set_state(q, [1.0, 1.5, 2.0], quat, object_position=[2.0, 2.5, 4.7])
    truth = world.truth()
    np.testing.assert_allclose(truth.q, q)
    np.testing.assert_allclose(truth.vehicle_position, [1.0, 1.5, 2.0])
    np.testing.assert_allclose(truth.vehicle_quat, quat)
    np.testing.assert_allclose(truth.object_position, [2.0, 2.5, 4.7])
    np.testing.assert_allclose(truth.v, 0.0)
    origin, rot = world.site_pose("vehicle_origin")
    np.testing.assert_allclose(origin, [1.0, 1.5, 2.0], atol=1e-12)
    np.testing.assert_allclose(rot, quat_to_mat(quat), atol=1e-12)
    est = world.true_estimate()
    np.testing.assert_allclose(est.object_position, rot.T @ (truth.object_position - origin))


# --- timing and commands -----------------------------------------------------------------


def test_vehicle_ticks_every_tenth_arm_tick_and_time_advances_one_period() -> None:
    world = World(WorldConfig.ideal())
    ticks = []
    for _ in range(25):
        ticks.append(world.is_vehicle_tick())
        world.step(np.zeros(7), None)
    assert [i for i, t in enumerate(ticks) if t] == [0, 10, 20]
    assert world.time == pytest.approx(0.25)
    assert world.data.time == pytest.approx(0.25)


def test_vehicle_command_is_held_until_the_next_one() -> None:
    world = World(WorldConfig.ideal(tracking=TrackingErrorConfig(enabled=False)))
    v = np.array([0.1, 0.0, 0.0, 0.05])
    world.step(np.zeros(7), v)
    for _ in range(9):
        world.step(np.zeros(7))
        np.testing.assert_array_equal(world.v_command, v)
        np.testing.assert_array_equal(world.v_servo_reference, v)
    world.step(np.zeros(7), np.zeros(4))
    np.testing.assert_array_equal(world.v_command, np.zeros(4))


def test_tracking_error_makes_the_servo_reference_differ_from_the_command() -> None:
    world = World(WorldConfig(), seed=1)
    v = np.array([0.2, 0.0, 0.0, 0.0])
    refs = []
    for i in range(300):
        world.step(np.zeros(7), v if i == 0 else None)
        refs.append(world.v_servo_reference)
    refs_a = np.array(refs)
    assert np.abs(refs_a - v).max() > 0.005  # scale, bias and coloured noise
    assert np.abs(refs_a - v).max() < 0.2
    assert np.std(np.diff(refs_a[:, 0])) < 0.01  # coloured: smooth from tick to tick


def test_sea_current_varies_slowly_around_its_mean() -> None:
    cfg = WorldConfig.ideal(current=CurrentConfig(mean_speed=0.1, direction=0.0, sigma=0.03))
    world = World(cfg, seed=2)
    cur = []
    for _ in range(1000):
        world.step(np.zeros(7), np.zeros(4))
        cur.append(world.truth().current)
    c = np.array(cur)
    assert np.all(c[:, 2] == 0.0)  # horizontal by default
    assert np.abs(c[:, 0] - 0.1).max() < 0.15
    assert np.abs(np.diff(c, axis=0)).max() < 0.01
    np.testing.assert_array_equal(world.model.opt.wind, c[-1])


def test_gauss_markov_is_the_exact_discretization_on_its_own_stream() -> None:
    """x[k+1] = a x[k] + sigma sqrt(1 - a^2) n[k] with n[k] the stream's next d normals,
    evaluated in that order (the update draws into a buffer)."""
    sigma, tau, dt = np.array([0.03, 0.02, 0.0]), 2.0, 0.01
    gm = GaussMarkov(sigma, tau, dt, np.random.default_rng(5))
    ref = np.random.default_rng(5)
    a = math.exp(-dt / tau)
    b = sigma * math.sqrt(1.0 - a * a)
    x = sigma * ref.standard_normal(3)
    np.testing.assert_array_equal(gm.x, x)
    for _ in range(200):
        x = x * a + b * ref.standard_normal(3)
        np.testing.assert_array_equal(gm.update(), x)
    assert gm.x[2] == 0.0  # a zero sigma keeps its component at zero


# --- determinism and warnings ------------------------------------------------------------


def _trace(world: World, seconds: float = 3.0) -> np.ndarray:
    qdot = np.array([0.05, -0.03, 0.04, 0.03, -0.05, 0.02, 0.1])
    v = np.array([0.1, 0.05, 0.02, 0.1])
    rows = []
    for _ in range(round(seconds / world.arm_dt)):
        world.step(qdot, v if world.is_vehicle_tick() else None)
        t, e = world.truth(), world.estimate()
        rows.append(
            np.concatenate(
                [
                    t.q,
                    t.qdot,
                    t.vehicle_position,
                    t.vehicle_quat,
                    t.v,
                    t.current,
                    t.ee_position,
                    e.q,
                    e.vehicle_position,
                    e.vehicle_quat,
                    e.v,
                    e.object_position,
                    e.object_rotation.ravel(),
                    [e.vision_age],
                ]
            )
        )
    return np.array(rows)


def test_same_seed_gives_bit_identical_traces_and_different_seeds_differ() -> None:
    cfg = WorldConfig(vision=VisionConfig(on_loss="odometry"))
    a = _trace(World(cfg, seed=11))
    b = _trace(World(cfg, seed=11))
    c = _trace(World(cfg, seed=12))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    world = World(cfg, seed=12)
    _trace(world, 1.0)
    world.reset(seed=11)
    assert np.array_equal(_trace(world), a)


@pytest.mark.slow  # a whole 60 s run (make test-slow)
def test_no_mujoco_warnings_over_a_sixty_second_run() -> None:
    res = run_demo(60.0, "4dof", seed=0)
    assert res["steps"] == 6000
    assert res["warnings"] == 0
    assert res["distance"] > 0.5  # the vehicle did move


def test_demo_prints_the_real_time_factor(capsys: pytest.CaptureFixture[str]) -> None:
    assert demo_main(["--duration", "0.5", "--repeat", "2", "--variant", "6dof"]) == 0
    out = capsys.readouterr().out
    assert "real-time factor" in out and "MuJoCo warnings: none" in out


def test_ideal_config_switches_everything_off() -> None:
    cfg = WorldConfig.ideal()
    assert not cfg.current.enabled and not cfg.tracking.enabled
    assert cfg.navigation.ideal and cfg.vision.ideal and cfg.encoders.ideal
    assert replace(cfg, variant="6dof").variant == "6dof"


# --- physical plausibility (health) --------------------------------------------------


def test_a_normal_run_stays_healthy() -> None:
    world = World(WorldConfig(), seed=3)  # current, tracking error, noisy sensors
    qdot = np.array([0.05, -0.03, 0.04, 0.03, -0.05, 0.02, 0.1])
    v = np.array([0.2, 0.05, 0.03, 0.1])
    for _ in range(300):
        world.step(qdot, v if world.is_vehicle_tick() else None)
        assert world.health() == ""


@pytest.mark.parametrize("rate", [1e300, -60.0])
def test_an_absurd_joint_rate_command_is_unhealthy_at_once(
    rate: float, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT on a warning
    world = World(WorldConfig.ideal())
    world.step(np.zeros(7))
    assert world.health() == ""
    qdot = np.zeros(7)
    qdot[2] = rate
    world.step(qdot)
    reason = world.health()
    assert "qdot[q3]" in reason and "plausibility bound 50 rad/s" in reason, reason
    world.step(np.zeros(7))
    assert world.health() == reason  # the first reason is kept
    world.reset()
    assert world.health() == ""


def test_an_absurd_vehicle_command_is_unhealthy() -> None:
    world = World(WorldConfig.ideal())
    world.step(np.zeros(7), np.array([0.0, 0.0, 0.0, 12.0]))
    assert "v[yaw] = 12 rad/s, beyond the plausibility bound 10 rad/s" in world.health()
    world = World(WorldConfig.ideal(variant="6dof"))
    world.step(np.zeros(7), np.array([0.0, -25.0, 0.0, 0.0, 0.0, 0.0]))
    assert "v[sway] = -25 m/s" in world.health()


def test_mujoco_warnings_resets_and_non_finite_states_are_unhealthy() -> None:
    world = World(WorldConfig.ideal())
    world.step(np.zeros(7))
    import mujoco

    world.data.warning.number[int(mujoco.mjtWarning.mjWARN_BADCTRL)] += 1  # a huge control
    assert "mjWARN_BADCTRL x1" in world.health()
    world.reset()
    world.step(np.zeros(7))
    world.data.time = 0.0  # as after MuJoCo's own mj_resetData
    assert "MuJoCo reset the simulation" in world.health()
    world.reset()
    world.step(np.zeros(7))
    world.data.qvel[7] = np.nan
    assert "non-finite qvel" in world.health()


def test_health_is_cheap_enough_for_every_tick() -> None:
    import timeit

    world = World(WorldConfig.ideal())
    world.step(np.zeros(7))
    per_call = min(timeit.repeat(world.health, number=200, repeat=3)) / 200
    assert per_call < 100e-6


def test_a_start_posture_outside_the_joint_stops_is_rejected() -> None:
    with pytest.raises(WorldConfigError, match=r"q_start is outside the joint stops.*q2 = 1.7"):
        World(WorldConfig(q_start=(0.0, 1.7, 0.0, -1.25, 0.0, 0.09, 0.0)))


def test_a_config_field_without_a_declared_range_is_a_programming_error() -> None:
    from dataclasses import dataclass

    from scenarios.config_fields import number, validate_fields

    @dataclass(frozen=True)
    class Bare:
        x: float = 1.0

        def __post_init__(self) -> None:
            validate_fields(self, "bare", WorldConfigError)

    with pytest.raises(TypeError, match=r"Bare\.x declares no FieldSpec"):
        Bare()
    with pytest.raises(TypeError, match="bounds must be finite"):
        number(1.0, 0.0, math.inf, "s", "unbounded")
