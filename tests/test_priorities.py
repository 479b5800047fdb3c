"""Priority orderings of section 4.5 and the Stack builder."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.contract import Stack
from scenarios.bench_stack import paper_start_estimate
from scenarios.priorities import (
    LEVEL_NAMES,
    Priorities,
    PriorityError,
    StackBuilder,
    builder_from_config,
    default_priorities,
)
from scenarios.robot import RobotKinematics

PAPER_4DOF = [
    "joint_limits",
    "camera_distance",
    "camera_height_lower",
    "camera_height_upper",
    "camera_centring",
    "manipulability",
    "elbow_angle",
    "ee_position",
    "ee_attitude",
    "vehicle_motion",
]


def _build(builder: StackBuilder) -> Stack:
    nv = builder.robot.n_vehicle
    return builder.build(
        paper_start_estimate(), dt=0.01, vehicle_tick=True, v_held=np.zeros(nv), time=0.0
    )


def test_paper_start_stack_has_the_section_4_5_orderings() -> None:
    stack = _build(StackBuilder(RobotKinematics("4dof")))
    assert [lv.name for lv in stack.levels] == PAPER_4DOF
    assert [lv.m for lv in stack.levels] == [14, 1, 1, 1, 1, 1, 1, 3, 3, 4]
    assert (stack.n_arm, stack.n_vehicle, stack.n) == (7, 4, 11)
    assert [lv.name for lv in stack.arm_levels] == [
        "joint_limits",
        "manipulability",
        "elbow_angle",
        "ee_position",
        "ee_attitude",
    ]
    assert [lv.name for lv in stack.vehicle_levels] == [
        "joint_limits",
        "camera_distance",
        "camera_height_lower",
        "camera_height_upper",
        "camera_centring",
        "manipulability",
        "elbow_angle",
        "ee_position",
        "ee_attitude",
    ]
    # objectives computed once: the orderings share Level objects
    by_name = {lv.name: lv for lv in stack.levels}
    assert all(lv is by_name[lv.name] for lv in stack.arm_levels + stack.vehicle_levels)
    jl = by_name["joint_limits"]
    assert [o.name for o in jl.objectives][:2] == ["joint_limit_q1_lower", "joint_limit_q1_upper"]
    np.testing.assert_allclose(jl.value[::2], [0, 1.26, 0, -1.25, 0, 0.09, 0])
    # object at [2.5, 2, 4.75] - [2.15, 1, 3] in the vehicle frame, camera at [0.45, 0.25, 0.45]
    p = np.array([0.35, 1.0, 1.75]) - [0.45, 0.25, 0.45]
    assert by_name["camera_distance"].value[0] == pytest.approx(math.hypot(p[0], p[1]))
    assert by_name["camera_height_upper"].value[0] == pytest.approx(1.3)
    assert by_name["camera_centring"].value[0] == pytest.approx(
        math.atan2(math.hypot(p[0], p[1]), p[2])
    )
    assert by_name["elbow_angle"].value[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(stack.v_measured, np.zeros(4))


def test_six_dof_puts_horizontal_attitude_after_joint_limits() -> None:
    stack = _build(StackBuilder(RobotKinematics("6dof")))
    assert [lv.name for lv in stack.levels][:3] == [
        "joint_limits",
        "horizontal_attitude",
        "camera_distance",
    ]
    assert stack.n == 13
    assert stack.levels[-1].m == 6


def test_v_measured_takes_the_actuated_twist_components() -> None:
    builder = StackBuilder(RobotKinematics("4dof"))
    est = paper_start_estimate()
    est = type(est)(**{**est.__dict__, "v": np.arange(6.0)})
    stack = builder.build(est, dt=0.01, vehicle_tick=False, v_held=np.ones(4), time=1.0)
    np.testing.assert_array_equal(stack.v_measured, [0.0, 1.0, 2.0, 5.0])
    np.testing.assert_array_equal(stack.v_held, np.ones(4))
    assert stack.vehicle_tick is False and stack.time == 1.0


def test_occlusion_set_is_off_by_default_and_can_be_enabled() -> None:
    assert "occlusion_l" not in default_priorities("4dof").centralized
    pr = default_priorities("4dof", occlusion=True)
    names = list(pr.centralized)
    assert names[names.index("elbow_angle") + 1 : names.index("ee_position")] == [
        "occlusion_l",
        "occlusion_tau",
        "occlusion_eta",
    ]
    stack = _build(StackBuilder(RobotKinematics("4dof"), priorities=pr))
    assert "occlusion_eta" in [lv.name for lv in stack.levels]


def test_reorder_and_drop_from_plain_configuration() -> None:
    cfg = {"centralized": ["joint_limits", "manipulability", "camera_height", "ee_position"]}
    pr = Priorities.from_config(cfg)
    assert pr.centralized == (
        "joint_limits",
        "manipulability",
        "camera_height_lower",
        "camera_height_upper",
        "ee_position",
    )
    assert pr.arm == default_priorities().arm
    assert Priorities.from_config(pr.to_dict()) == pr
    builder = builder_from_config("4dof", {"manipulability_min": 0.04}, cfg)
    stack = _build(builder)
    assert [lv.name for lv in stack.levels][1] == "manipulability"
    assert stack.levels[1].objectives[0].bound == 0.04
    assert "camera_centring" not in {o.name for o in stack.objectives()} - {
        o.name for lv in stack.vehicle_levels for o in lv.objectives
    }
    pr2 = Priorities.from_config(["ee_position", "joint_limits"])
    assert pr2.centralized == ("ee_position", "joint_limits")


@pytest.mark.parametrize(
    ("config", "match"),
    [
        ({"centralized": ["joint_limit"]}, "unknown level names"),
        ({"centralized": ["joint_limits", "joint_limits"]}, "duplicate"),
        ({"arm": []}, "empty"),
        ({"centralised": ["joint_limits"]}, "unknown priority keys"),
        ({"vehicle": "joint_limits"}, "list of level names"),
        ("joint_limits", "string"),
    ],
)
def test_bad_priorities_are_rejected_with_the_valid_names(config, match: str) -> None:
    with pytest.raises(PriorityError, match=match) as err:
        Priorities.from_config(config)
    if "unknown level" in match:
        assert all(name in str(err.value) for name in LEVEL_NAMES)


def test_horizontal_attitude_needs_the_six_dof_vehicle() -> None:
    pr = Priorities.from_config({"centralized": ["joint_limits", "horizontal_attitude"]})
    with pytest.raises(PriorityError, match="6-DOF"):
        StackBuilder(RobotKinematics("4dof"), priorities=pr)


def test_fast_and_validated_builds_agree() -> None:
    fast = StackBuilder(RobotKinematics("6dof"), fast=True)
    _build(fast)  # the first build validates and records the templates
    a = _build(fast)
    b = _build(StackBuilder(RobotKinematics("6dof"), fast=False))
    for la, lb in zip(a.levels, b.levels, strict=True):
        assert la.name == lb.name
        np.testing.assert_array_equal(la.value, lb.value)
        np.testing.assert_array_equal(la.jacobian, lb.jacobian)


# --- validation of every built Stack (StackBuilder._validate) -------------------------------


def _poisoned_kernel(monkeypatch: pytest.MonkeyPatch, entry: int) -> None:
    """The compiled objectives write NaN into value entry ``entry`` from now on."""
    import scenarios.objectives as objectives_module

    kernel = objectives_module._kernel
    real = kernel.objectives_kernel

    def poisoned(*args: object) -> None:
        real(*args)
        args[-2][entry] = math.nan  # type: ignore[index]

    monkeypatch.setattr(kernel, "objectives_kernel", poisoned)


@pytest.mark.parametrize("variant", ["4dof", "6dof"])
def test_a_non_finite_objective_after_the_first_build_is_refused_by_name(
    monkeypatch: pytest.MonkeyPatch, variant: str
) -> None:
    # the first Stack of a layout gets the full check, the next ones the check of their
    # numbers: a NaN on a later tick must still be refused, naming the objective
    from bench.contract import ContractError

    builder = StackBuilder(RobotKinematics(variant))
    for _ in range(3):
        _build(builder)
    plan = builder.computer.last_buffers[2]
    value_entries, _ = builder.computer.slot_rows(plan)["ee_position"]
    _poisoned_kernel(monkeypatch, value_entries.start + 1)
    with pytest.raises(ContractError, match="non-finite entries in ee_position"):
        _build(builder)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"dt": 0.0}, "dt must be a positive"),
        ({"dt": math.nan}, "dt must be a positive"),
        ({"v_held": np.full(4, math.nan)}, "v_measured / v_held"),
        ({"v_held": np.zeros(3)}, r"v_held has shape \(3,\)"),
    ],
)
def test_bad_arguments_after_the_first_build_are_refused(change: dict, match: str) -> None:
    from bench.contract import ContractError

    builder = StackBuilder(RobotKinematics("4dof"))
    for _ in range(2):
        _build(builder)
    args = {"dt": 0.01, "vehicle_tick": True, "v_held": np.zeros(4), "time": 0.0, **change}
    with pytest.raises(ContractError, match=match):
        builder.build(paper_start_estimate(), **args)


def test_the_built_stack_reads_as_validated() -> None:
    builder = StackBuilder(RobotKinematics("4dof"))
    stacks = [_build(builder) for _ in range(3)]
    assert all(s.validate for s in stacks)
