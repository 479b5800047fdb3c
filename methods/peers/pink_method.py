"""pink (pin-pink, on pinocchio) run as a method: one ``pink.solve_ik`` per tick.

The QP pink builds over its tangent step ``dq = v_t dt`` (``v_t`` mapped to ``y`` by
:mod:`methods.peers.mapping`)::

    min  sum_tasks cost^2 ||J_task dq + alpha e_task||^2  +  damping ||dq||^2
    s.t. ConfigurationLimit:  gain (q_min - q) <= dq <= gain (q_max - q)      (arm joints)
         VelocityLimit:       |dq_i| <= v_max dt                              (arm joints)
         FloatingBaseVelocityLimit: unactuated twist components = 0          (4-DOF vehicle)
         barriers:            -J_h dq / dt <= gain h                          (CBF, hard)

Tasks and barriers, from ``stack.levels`` (split as in :mod:`methods.peers._common`):

* ``FrameTask(ee_site)`` toward the grasp pose (``Scene.goal_position``/``goal_rotation``):
  pink's SE(3) error ``log(T_ee^-1 T_goal)`` in the grasp frame, position cost
  ``sqrt(w(ee_position))``, orientation cost ``sqrt(w(ee_attitude))``, gain
  ``alpha = gamma dt`` with the ``ee_position`` objective's gamma;
* ``DampingTask(damping_cost)`` on the arm joints (pink leaves the root joint out);
* ``vehicle_motion`` (eq. 45) as a custom task (pink has no task on the floating-base
  velocity): ``v = 0`` with weight ``w(vehicle_motion)``;
* joint limits: pink's ``ConfigurationLimit`` with the model's limits set to the Stack's
  hard bounds (``joint_bounds="stack"``), gain ``config_limit_gain`` (pink's 0.5);
* camera height (lower and upper): pink's ``PositionBarrier`` on the camera frame's world
  z (``camera_frame``; None turns them into custom rows);
* the other inequalities (camera distance and centring, manipulability, elbow angle,
  horizontal attitude, occlusion): one custom ``Barrier`` from the Stack's rows, gain gamma.

``solve_ik`` runs with ``safety_break=False``: pink's default stops with an exception when
the measured configuration is outside the configuration limit, which happens by servo
overshoot past the hard bound; the number of joints outside is reported instead
(``diagnostics["outside_limits"]``). ``NoSolutionFound`` (an infeasible QP: hard barriers,
limits and velocity bounds in conflict) is a ``Command.failure``.

Without ``Stack.scene`` (synthetic stacks) the model is a placeholder chain of prismatic
joints whose tangent is ``y``; every objective is then a custom task or barrier
(``diagnostics["stack_only"] = 1``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from bench.contract import Command, Stack
from bench.params import Param
from methods.peers._common import (
    DAMPED_DESCRIPTION,
    PeerMethod,
    Split,
    changed_joint_bounds,
    common_params,
    custom_rows,
    damped_params,
    frame_task_costs,
    objective_at,
    register_peer,
    set_task_rows,
    split_stack,
    state_key,
    task_gain,
)
from methods.peers.mapping import TangentMap, identity_tangent_map, pink_tangent_map


@register_peer(
    "pink",
    library="pink",
    description="pink.solve_ik (pinocchio): frame task, damping task, configuration and "
    "velocity limits, control-barrier functions for the other inequalities",
)
class PinkMethod(PeerMethod):
    """The pink library as a method (module docstring)."""

    LIBRARY: ClassVar[str] = "pink"
    PARAMS: ClassVar[tuple[Param, ...]] = (
        *common_params(0.5, "pink"),
        Param(
            "camera_frame",
            "camera",
            "frame for pink's PositionBarrier on the camera height (None: custom barrier rows)",
            type="str",
            none_ok=True,
        ),
    )

    # ------------------------------------------------------------------ build (untimed)
    def _build(self, stack: Stack) -> dict[str, Any]:
        import pink
        import pinocchio as pin
        from pink.barriers import PositionBarrier

        from methods.peers import _pink_parts as parts

        p = self.params
        sc = stack.scene
        st: dict[str, Any] = {"key": state_key(stack)}
        if sc is not None:
            model = parts.load_model(sc.model_path)
            arm_idx_q = [model.joints[model.getJointId(j)].idx_q for j in sc.arm_joints]
            arm_idx_v = [model.joints[model.getJointId(j)].idx_v for j in sc.arm_joints]
            tmap = pink_tangent_map(arm_idx_v, sc.vehicle_dofs, model.nv)
            camera = p["camera_frame"]
            use_pb = camera is not None and model.existFrame(camera)
            split = split_stack(stack, p["base"], scene=True, position_barrier=use_pb)
        else:
            model = parts.placeholder_model(stack.n)
            arm_idx_q = arm_idx_v = list(range(stack.n_arm))
            tmap = identity_tangent_map(stack.n)
            split = split_stack(stack, p["base"], scene=False)
            use_pb = False
        data = model.createData()
        q0 = pin.neutral(model)
        config = pink.Configuration(model, data, q0, copy_data=False)
        model_lo = np.array([model.lowerPositionLimit[i] for i in arm_idx_q])
        model_up = np.array([model.upperPositionLimit[i] for i in arm_idx_q])
        limits = self._limits(model, sc, arm_idx_v)
        # tasks
        tasks: list[Any] = [pink.tasks.DampingTask(cost=p["damping_cost"])]
        frame_task = None
        lead, pos_cost, att_cost = frame_task_costs(split)
        if sc is not None and lead is not None:
            frame_task = pink.tasks.FrameTask(sc.ee_site, pos_cost, att_cost)
            tasks.append(frame_task)
        row_tasks = [parts.StackRowTask(objective_at(stack, pos).name) for pos in split.tasks]
        tasks += row_tasks
        # barriers
        barriers: list[Any] = []
        rows_barrier = parts.StackRowsBarrier()
        height = None
        if use_pb and (split.height_lower or split.height_upper):
            height = PositionBarrier(
                p["camera_frame"],
                indices=[2],
                p_min=np.zeros(1) if split.height_upper else None,
                p_max=np.zeros(1) if split.height_lower else None,
            )
            barriers.append(height)
        st.update(
            model=model,
            config=config,
            q=q0.copy(),
            arm_idx_q=np.array(arm_idx_q, dtype=np.intp),
            tmap=tmap,
            split=split,
            limits=limits,
            tasks=tasks,
            frame_task=frame_task,
            frame_lead=lead,
            row_tasks=row_tasks,
            barriers=barriers,
            rows_barrier=rows_barrier,
            height=height,
            model_bounds=(model_lo, model_up),
            bounds=None,
            counter=parts.limit_warning_counter(),
            refresh=parts.refresh,
            pin=pin,
            solve_ik=pink.solve_ik,
            errors=(pink.exceptions.NoSolutionFound, _qp_error()),
        )
        return st

    def _limits(self, model: Any, sc: Any, arm_idx_v: list[int]) -> list[Any]:
        """pink's joint velocity box, configuration limit and 4-DOF roll/pitch freeze."""
        from pink.limits import ConfigurationLimit, FloatingBaseVelocityLimit, VelocityLimit

        from methods.peers import _pink_parts as parts

        vmax = np.zeros(model.nv)
        vmax[arm_idx_v] = self.params["max_joint_velocity"]
        limits: list[Any] = [VelocityLimit(model, vmax)]
        if sc is not None:
            limits.insert(0, ConfigurationLimit(model, self.params["config_limit_gain"]))
            free = [d for d in range(6) if d not in sc.vehicle_dofs]
            if free:
                tw = np.full(6, np.inf)
                tw[free] = 0.0
                limits.append(
                    FloatingBaseVelocityLimit(model, parts.root_frame(model), tw[:3], tw[3:])
                )
        return limits

    # ------------------------------------------------------------------ solve (timed)
    def _update_scene(self, st: dict[str, Any], stack: Stack, split: Split) -> None:
        """Configuration, joint bounds, frame target and camera-height barrier of this tick."""
        sc = stack.scene
        assert sc is not None
        config, model, dt = st["config"], st["model"], stack.dt
        q = st["q"]
        quat = np.asarray(sc.vehicle_quat, dtype=float)
        quat = quat / np.linalg.norm(quat)
        q[0:3] = sc.vehicle_position
        q[3:6] = quat[1:]
        q[6] = quat[0]
        q[st["arm_idx_q"]] = sc.q_arm
        stack_bounds = self.params["joint_bounds"] == "stack"
        if stack_bounds and (new := changed_joint_bounds(st, stack, split)) is not None:
            lower = model.lowerPositionLimit
            upper = model.upperPositionLimit
            lower[st["arm_idx_q"]] = new[0]
            upper[st["arm_idx_q"]] = new[1]
            model.lowerPositionLimit = lower
            model.upperPositionLimit = upper
        config.update(q)
        ft = st["frame_task"]
        if ft is not None:
            pin = st["pin"]
            ft.set_target(pin.SE3(np.asarray(sc.goal_rotation), np.asarray(sc.goal_position)))
            ft.gain = task_gain(objective_at(stack, st["frame_lead"]).gain, dt)
        hb = st["height"]
        if hb is not None:
            z_cam = float(config.get_transform_frame_to_world(hb.frame).translation[2])
            gains = []
            if split.height_upper:  # h <= h_M  <=>  z_cam >= z_obj - h_M
                o = objective_at(stack, split.height_upper)
                hb.p_min = np.array([z_cam + float(o.value[0]) - o.bound])
                gains.append(o.gain)
            if split.height_lower:  # h >= h_m  <=>  z_cam <= z_obj - h_m
                o = objective_at(stack, split.height_lower)
                hb.p_max = np.array([z_cam + float(o.value[0]) - o.bound])
                gains.append(o.gain)
            hb.gain = np.array(gains)
            st["refresh"](hb)

    def solve(self, stack: Stack) -> Command:
        st = self._current_state(stack)
        split: Split = st["split"]
        tmap: TangentMap = st["tmap"]
        P = tmap.P
        dt = stack.dt
        sc = stack.scene
        # custom rows first: they carry the Stack's numbers (checked before any solver call)
        rows = custom_rows(stack, split)
        if rows is None:
            return Command.failure(stack, "non-finite or absurd entries in the Stack's rows")
        h, jac, gam, task_rows = rows
        config = st["config"]
        if sc is not None:
            self._update_scene(st, stack, split)
        set_task_rows(st["row_tasks"], task_rows, P, dt)
        barriers = st["barriers"]
        if h.size:
            rb = st["rows_barrier"]
            rb.set_rows(h, jac @ P, gam)
            barriers = [*barriers, rb]
        counter = st["counter"]
        before = counter.count
        try:
            v_t = st["solve_ik"](
                config,
                st["tasks"],
                dt,
                solver=self.params["solver"],
                damping=self.params["damping"],
                limits=st["limits"],
                barriers=barriers,
                safety_break=False,
            )
        except st["errors"] as exc:
            return Command.failure(stack, f"pink.solve_ik: {type(exc).__name__}: {exc}")
        diag = {
            "outside_limits": float(counter.count - before),
            "stack_only": 0.0 if sc is not None else 1.0,
        }
        return self._command(P @ v_t, stack, diag)


def _qp_error() -> type[Exception]:
    from qpsolvers.exceptions import QPError

    return QPError


@register_peer("pink.damped", library="pink", description=f"pink {DAMPED_DESCRIPTION}")
class PinkMethodDamped(PinkMethod):
    """``pink`` with ``damping_cost = DAMPED_COST`` (:mod:`methods.peers._common`) by default
    (a registered method rather than a ``register_variant`` so that the sweep, which resolves
    registered names, runs it)."""

    PARAMS: ClassVar[tuple[Param, ...]] = damped_params(PinkMethod.PARAMS)
