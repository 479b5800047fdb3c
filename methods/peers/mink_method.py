"""mink (on MuJoCo) run as a method: one ``mink.solve_ik`` per tick.

The QP mink builds over its tangent step ``dq = qvel dt`` (MuJoCo's ``qvel``: the vehicle's
linear velocity in the world frame, its angular velocity in the body frame, then the arm
joints; mapped to ``y`` by :mod:`methods.peers.mapping`)::

    min  sum_tasks ||cost * (J_task dq + alpha e_task)||^2  +  damping ||dq||^2
    s.t. ConfigurationLimit:  gain (q_min - q) <= dq <= gain (q_max - q)      (arm joints)
         VelocityLimit:       |dq_i| <= v_max dt                              (arm joints)
         custom limits:       -J_h dq <= gamma dt h                           (hard)
         DofFreezingTask (equality constraint): unactuated twist components = 0 (4-DOF)

Tasks and limits, from ``stack.levels`` (split as in :mod:`methods.peers._common`):

* ``FrameTask(ee_site, "site")`` toward the grasp pose: mink's SE(3) error (right-minus,
  in the grasp frame), position cost ``sqrt(w(ee_position))``, orientation cost
  ``sqrt(w(ee_attitude))``, gain ``alpha = gamma dt``;
* ``DampingTask(damping_cost)`` on the arm joints (mink leaves free joints out);
* ``vehicle_motion`` (eq. 45) as a custom task (mink has none on a free joint's velocity);
* joint limits: mink's ``ConfigurationLimit`` (gain ``config_limit_gain``, mink's 0.95) with
  its bounds set to the Stack's hard bounds (``joint_bounds="stack"``);
* every other inequality (camera, manipulability, elbow angle, ...): one custom ``Limit``
  from the Stack's rows (mink's limits are all hard constraints; its only barrier-like
  limit, CollisionAvoidanceLimit, is about geom distances);
* roll and pitch of the 4-DOF vehicle: mink's ``DofFreezingTask`` passed as an equality
  constraint (mink's documented way to hold DOFs exactly).

``safety_break=False`` is mink's own default (an out-of-limit configuration is logged at
debug level). ``NoSolutionFound`` is a ``Command.failure``. Without ``Stack.scene`` the
model is a placeholder chain of slide joints whose tangent is ``y`` and every objective is a
custom task or limit (``diagnostics["stack_only"] = 1``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from bench.contract import Array, Command, Stack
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
from methods.peers.mapping import identity_tangent_map, mink_tangent_map


@register_peer(
    "mink",
    library="mink",
    description="mink.solve_ik (MuJoCo): frame task, damping task, configuration and "
    "velocity limits, custom hard limits for the other inequalities",
)
class MinkMethod(PeerMethod):
    """The mink library as a method (module docstring)."""

    LIBRARY: ClassVar[str] = "mink"
    PARAMS: ClassVar[tuple[Param, ...]] = common_params(0.95, "mink")

    # ------------------------------------------------------------------ build (untimed)
    def _build(self, stack: Stack) -> dict[str, Any]:
        import mink
        import mujoco
        from qpsolvers.exceptions import QPError

        from methods.peers import _mink_parts as parts

        p = self.params
        sc = stack.scene
        st: dict[str, Any] = {"key": state_key(stack)}
        if sc is not None:
            model = parts.load_model(sc.scene_path)
            arm_qadr = [int(model.joint(j).qposadr[0]) for j in sc.arm_joints]
            arm_dadr = [int(model.joint(j).dofadr[0]) for j in sc.arm_joints]
            body = model.body(sc.vehicle_body)
            jnt = int(body.jntadr[0])
            free_q, free_d = int(model.jnt_qposadr[jnt]), int(model.jnt_dofadr[jnt])
            tmap = mink_tangent_map(arm_dadr, sc.vehicle_dofs, model.nv, np.eye(3), free_d)
            split = split_stack(stack, p["base"], scene=True)
            lin = [(stack.n_arm + j, d) for j, d in enumerate(sc.vehicle_dofs) if d < 3]
            st.update(body_id=int(body.id), free_q=free_q, free_d=free_d, lin=lin)
        else:
            model = parts.placeholder_model(stack.n)
            arm_qadr = arm_dadr = list(range(stack.n_arm))
            tmap = identity_tangent_map(stack.n)
            split = split_stack(stack, p["base"], scene=False)
        config = mink.Configuration(model)
        vmax = p["max_joint_velocity"]
        names = [model.joint(int(model.dof_jntid[d])).name for d in arm_dadr]
        limits: list[Any] = [mink.VelocityLimit(model, dict.fromkeys(names, vmax))]
        constraints: list[Any] = []
        config_limit = None
        if sc is not None:
            config_limit = mink.ConfigurationLimit(model, gain=p["config_limit_gain"])
            limits.insert(0, config_limit)
            frozen = [st["free_d"] + d for d in range(6) if d not in sc.vehicle_dofs]
            if frozen:
                constraints.append(mink.DofFreezingTask(model, dof_indices=frozen))
        tasks: list[Any] = [mink.DampingTask(model, cost=p["damping_cost"])]
        frame_task = None
        lead, pos_cost, att_cost = frame_task_costs(split)
        if sc is not None and lead is not None:
            frame_task = mink.FrameTask(sc.ee_site, "site", pos_cost, att_cost)
            tasks.append(frame_task)
        row_tasks = [parts.StackRowTask(objective_at(stack, pos).name) for pos in split.tasks]
        tasks += row_tasks
        rows_limit = parts.StackRowsLimit()
        limits.append(rows_limit)
        model_lo = np.array([model.jnt_range[model.dof_jntid[d], 0] for d in arm_dadr])
        model_up = np.array([model.jnt_range[model.dof_jntid[d], 1] for d in arm_dadr])
        st.update(
            model=model,
            config=config,
            q=model.qpos0.copy(),
            arm_qadr=np.array(arm_qadr, dtype=np.intp),
            P=tmap.P.copy(),
            split=split,
            limits=limits,
            constraints=constraints,
            config_limit=config_limit,
            tasks=tasks,
            frame_task=frame_task,
            frame_lead=lead,
            row_tasks=row_tasks,
            rows_limit=rows_limit,
            model_bounds=(model_lo, model_up),
            bounds=None,
            quat=np.empty(4),
            mat2quat=mujoco.mju_mat2Quat,
            SE3=mink.SE3,
            solve_ik=mink.solve_ik,
            errors=(mink.exceptions.NoSolutionFound, QPError),
        )
        return st

    # ------------------------------------------------------------------ solve (timed)
    def solve(self, stack: Stack) -> Command:
        st = self._current_state(stack)
        split: Split = st["split"]
        P: Array = st["P"]
        dt = stack.dt
        sc = stack.scene
        rows = custom_rows(stack, split)
        if rows is None:
            return Command.failure(stack, "non-finite or absurd entries in the Stack's rows")
        h, jac, gam, task_rows = rows
        config = st["config"]
        if sc is not None:
            q = st["q"]
            a = st["free_q"]
            quat = np.asarray(sc.vehicle_quat, dtype=float)
            q[a : a + 3] = sc.vehicle_position
            q[a + 3 : a + 7] = quat / np.linalg.norm(quat)
            q[st["arm_qadr"]] = sc.q_arm
            stack_bounds = self.params["joint_bounds"] == "stack"
            if stack_bounds and (new := changed_joint_bounds(st, stack, split)) is not None:
                cl = st["config_limit"]
                cl.lower[st["arm_qadr"]] = new[0]
                cl.upper[st["arm_qadr"]] = new[1]
            config.update(q)
            # y from qvel: the linear rows of P are rows of R^T (R = vehicle to world)
            rot = config.data.xmat[st["body_id"]].reshape(3, 3)
            fd = st["free_d"]
            for c, d in st["lin"]:
                P[c, fd : fd + 3] = rot[:, d]
            ft = st["frame_task"]
            if ft is not None:
                wq = st["quat"]
                st["mat2quat"](wq, np.ascontiguousarray(sc.goal_rotation, dtype=float).ravel())
                ft.set_target(st["SE3"](wxyz_xyz=np.concatenate((wq, sc.goal_position))))
                ft.gain = task_gain(objective_at(stack, st["frame_lead"]).gain, dt)
        set_task_rows(st["row_tasks"], task_rows, P, dt)
        st["rows_limit"].set_rows(h, jac @ P, gam)
        try:
            v_t = st["solve_ik"](
                config,
                st["tasks"],
                dt,
                solver=self.params["solver"],
                damping=self.params["damping"],
                safety_break=False,
                limits=st["limits"],
                constraints=st["constraints"] or None,
            )
        except st["errors"] as exc:
            return Command.failure(stack, f"mink.solve_ik: {type(exc).__name__}: {exc}")
        return self._command(P @ v_t, stack, {"stack_only": 0.0 if sc is not None else 1.0})


@register_peer("mink.damped", library="mink", description=f"mink {DAMPED_DESCRIPTION}")
class MinkMethodDamped(MinkMethod):
    """``mink`` with ``damping_cost = DAMPED_COST`` (:mod:`methods.peers._common`) by default
    (a registered method rather than a ``register_variant`` so that the sweep, which resolves
    registered names, runs it)."""

    PARAMS: ClassVar[tuple[Param, ...]] = damped_params(MinkMethod.PARAMS)
