"""One closed-loop run: (scenario, method, seed) -> trace and metrics row.

Per arm tick (section 4.4 of the paper; DESIGN.md section 2):

1. the harness builds the Stack from the *estimated* state (encoders, navigation, vision);
2. it calls ``method.solve(stack)`` — the only timed call (``perf_counter_ns`` and the
   thread's CPU time);
3. qdot goes to the arm servos every arm tick; v goes to the vehicle controller on vehicle
   ticks only (10 Hz) and is held in between, so centralized methods live under the same
   multi-rate constraint as the DP coordinator;
4. the world advances one arm period.

A method that raises, returns a malformed or non-finite command, or reports failure ends its
run with status ``failed`` and the reason; the sweep goes on (see :mod:`bench.executors`).
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from bench.contract import Command, Method, Stack
from bench.metrics import compute_metrics
from bench.registry import make_method

if TYPE_CHECKING:
    from scenarios.world import World

TickCallback = Callable[["World", Command, float], None]
"""``on_tick(world, command, time)`` of :func:`run`: called after each world step [s]."""

JOINTS = tuple(f"q{i}" for i in range(1, 8))
TWIST = ("u", "v", "w", "p", "q", "r")
TIMING_COLUMNS = ("solve_ns", "solve_cpu_ns")
"""Trace columns that differ between identical runs (excluded from determinism checks)."""


@dataclass(frozen=True)
class RunSpec:
    """What to run.

    Attributes:
        suite: suite name (for the results table).
        scenario: scenario name.
        method: method registry name or ``file.py:Class`` / ``module:Class`` spec.
        seed: run seed (world disturbances, sensor noise, randomized scenarios).
        method_params: keyword parameters of the method.
        world: extra world overrides (configuration files, ``--set``).
        objectives: extra objective-parameter overrides.
        priorities: priority orderings replacing the scenario's (``centralized``, ``arm``,
            ``vehicle``: lists of level names).
        duration: simulated time [s]; None for the scenario's own.
        fidelity_every: sample the priority-fidelity gap every this many vehicle ticks
            (0 disables it).
        time_limit: wall-clock limit of the run [s] (enforced by the executor).
    """

    suite: str
    scenario: str
    method: str
    seed: int = 0
    method_params: Mapping[str, Any] = field(default_factory=dict)
    world: Mapping[str, Any] = field(default_factory=dict)
    objectives: Mapping[str, Any] = field(default_factory=dict)
    priorities: Mapping[str, Any] = field(default_factory=dict)
    duration: float | None = None
    fidelity_every: int = 10
    time_limit: float = 600.0

    @property
    def method_slug(self) -> str:
        """File-system-safe method identifier."""
        keep = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in self.method)
        return keep.strip("_") or "method"

    @property
    def run_id(self) -> str:
        """Stable identifier, also the relative path of the run's files."""
        return f"{self.suite}__{self.scenario}__{self.method_slug}__seed{self.seed}"

    def key(self) -> dict[str, Any]:
        """The columns that identify the run in the results table."""
        return {
            "suite": self.suite,
            "scenario": self.scenario,
            "method": self.method,
            "seed": self.seed,
        }

    def settings(self) -> dict[str, Any]:
        """Everything that determines the run's result (for hashing)."""
        from bench.overrides import to_plain
        from scenarios.catalog import get_scenario

        return {
            "suite": self.suite,
            "scenario": get_scenario(self.scenario).settings(),
            "method": self.method,
            "seed": self.seed,
            "method_params": to_plain(dict(self.method_params)),
            "world": to_plain(dict(self.world)),
            "objectives": to_plain(dict(self.objectives)),
            "priorities": to_plain(dict(self.priorities)),
            "duration": self.duration,
            "fidelity_every": self.fidelity_every,
        }


@dataclass
class RunResult:
    """A finished (or failed) run: one results row and its trace."""

    row: dict[str, Any]
    trace: pd.DataFrame


def _rpy(quat: np.ndarray) -> tuple[float, float, float]:
    w, x, y, z = (float(c) for c in quat)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _rot_angle(r: np.ndarray) -> float:
    c = (float(np.trace(r)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def _objective_summary(stack: Stack) -> dict[str, float]:
    out: dict[str, float] = {}
    for o in stack.objectives():
        v = o.value
        out[o.name] = float(v[0]) if len(v) == 1 else math.sqrt(float(v @ v))
    return out


class Recorder:
    """Accumulates trace rows as lists of floats; builds the DataFrame once at the end."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)

    def frame(self) -> pd.DataFrame:
        if not self.rows:
            return pd.DataFrame({"time": np.zeros(0)})
        keys: dict[str, None] = {}
        for r in self.rows:
            keys.update(dict.fromkeys(r))
        return pd.DataFrame({k: [r.get(k, math.nan) for r in self.rows] for k in keys})


def run(spec: RunSpec, on_tick: TickCallback | None = None) -> RunResult:
    """Execute one run in this process and compute its metrics.

    Never raises for a method failure: the row's ``status`` is ``failed`` with a reason.
    Configuration errors (unknown names, bad parameters) do raise, before the loop.

    Args:
        spec: what to run.
        on_tick: optional ``on_tick(world, command, time)`` called after each world step
            with the command just applied and the new simulation time [s] (videos,
            :mod:`bench.render`); it must not change the world.
    """
    from scenarios.catalog import build_configs, get_scenario
    from scenarios.priorities import StackBuilder
    from scenarios.robot import RobotKinematics
    from scenarios.world import World

    scenario = get_scenario(spec.scenario).with_overrides(
        spec.world, spec.objectives, priorities=spec.priorities
    )
    wcfg, params, prio = build_configs(scenario, spec.seed)
    duration = float(spec.duration if spec.duration is not None else scenario.duration)
    method: Method = make_method(spec.method, **dict(spec.method_params))

    t_wall0 = time.perf_counter()
    world = World(wcfg, seed=spec.seed)
    robot = RobotKinematics(variant=wcfg.variant)
    builder = StackBuilder(robot, params, prio)
    lower, upper = world.joint_limits()
    n_ticks = round(duration / world.arm_dt)
    dofs = world.vehicle_dofs
    dof_names = [TWIST[i] for i in dofs]
    v_held = np.zeros(world.n_vehicle)
    grasp_rot = _grasp_rot(params)
    rec = Recorder()
    status, reason = "ok", ""
    kinds: dict[str, str] = {}
    bounds: dict[str, tuple[float, float]] = {}
    oracle = None
    residuals = None
    if spec.fidelity_every > 0:
        try:
            from methods._qp_formulation import level_residuals
            from methods.hqp_daqp import lexicographic_optimum

            oracle, residuals = lexicographic_optimum, level_residuals
        except Exception:  # daqp missing: fidelity not sampled, stated in the report
            oracle = None
    t_world = t_build = t_solve = t_fid = 0.0
    vehicle_ticks_seen = 0
    prev_cmd: Command | None = None
    for k in range(n_ticks):
        vt = world.is_vehicle_tick()
        tb = time.perf_counter()
        est = world.estimate()
        try:
            stack = builder.build(
                est, dt=world.arm_dt, vehicle_tick=vt, v_held=v_held, time=world.time
            )
        except Exception as exc:
            status, reason = "failed", f"stack build failed at step {k}: {exc}"
            break
        t_build += time.perf_counter() - tb
        if k == 0:
            method.setup(stack)
            for o in stack.objectives():
                kinds[o.name] = o.kind
                bounds[o.name] = (o.bound, o.band)
        t0 = time.perf_counter_ns()
        c0 = time.thread_time_ns()
        try:
            cmd = method.solve(stack)
        except Exception as exc:
            c1 = time.thread_time_ns()
            t1 = time.perf_counter_ns()
            status = "failed"
            reason = f"exception at step {k}: {type(exc).__name__}: {exc}"
            tb_txt = traceback.format_exc(limit=3)
            reason += " | " + tb_txt.strip().splitlines()[-1] if tb_txt else ""
            break
        c1 = time.thread_time_ns()
        t1 = time.perf_counter_ns()
        t_solve += (t1 - t0) * 1e-9
        if not isinstance(cmd, Command):
            status, reason = "failed", f"solve returned {type(cmd).__name__}, not a Command"
            break
        cmd = cmd.check(stack)
        if not cmd.ok:
            status, reason = "failed", f"method failure at step {k}: {cmd.reason}"
            break
        if vt:
            v_held = np.asarray(cmd.v, dtype=float).copy()
        tw = time.perf_counter()
        truth = world.truth()
        t_world += time.perf_counter() - tw
        row: dict[str, Any] = {"time": world.time, "vehicle_tick": vt}
        for j, name in enumerate(JOINTS):
            row[f"q/{name}"] = float(truth.q[j])
            row[f"qdot_cmd/{name}"] = float(cmd.qdot[j])
        v_meas = np.asarray(stack.v_measured)
        for j, name in enumerate(dof_names):
            row[f"v_cmd/{name}"] = float(v_held[j])
            row[f"v_meas/{name}"] = float(v_meas[j])
            row[f"v_true/{name}"] = float(truth.v[dofs[j]])
        row["pos/x"], row["pos/y"], row["pos/z"] = (float(c) for c in truth.vehicle_position)
        row["att/roll"], row["att/pitch"], row["att/yaw"] = _rpy(truth.vehicle_quat)
        for name, val in _objective_summary(stack).items():
            row[f"obj/{name}"] = val
        goal = truth.object_rotation @ grasp_rot
        row["ee_pos_err"] = float(np.linalg.norm(truth.ee_position - _grasp_world(truth, params)))
        row["ee_rot_err"] = _rot_angle(goal.T @ truth.ee_rotation)
        row["in_cone"] = bool(truth.in_cone)
        row["occluded"] = bool(truth.occluded)
        row["vision"] = est.vision
        row["current"] = float(np.linalg.norm(truth.current))
        row["solve_ns"] = t1 - t0
        row["solve_cpu_ns"] = c1 - c0
        for key, val in cmd.diagnostics.items():
            row[f"diag/{key}"] = float(val)
        if oracle is not None and residuals is not None and vt:
            vehicle_ticks_seen += 1
            if (vehicle_ticks_seen - 1) % spec.fidelity_every == 0:
                tf = time.perf_counter()
                try:
                    _, best = oracle(stack)
                    mine = residuals(stack, cmd.y)
                    for lv, b, m in zip(stack.levels, best, mine, strict=False):
                        row[f"fid/{lv.name}"] = max(0.0, float(m) - float(b))
                except Exception:
                    pass
                t_fid += time.perf_counter() - tf
        rec.add(row)
        prev_cmd = cmd
        tw = time.perf_counter()
        world.step(cmd.qdot, cmd.v if vt else None)
        t_world += time.perf_counter() - tw
        if on_tick is not None:
            on_tick(world, cmd, world.time)
    del prev_cmd
    wall = time.perf_counter() - t_wall0
    trace = rec.frame()
    for name, (b, band) in bounds.items():
        if f"obj/{name}" in trace:
            trace[f"bound/{name}"] = b
            trace[f"band/{name}"] = band
    row = {
        **spec.key(),
        "status": status,
        "reason": reason,
        "family": getattr(method, "family", ""),
        "centralized": bool(getattr(method, "centralized", True)),
        "ticks": len(trace),
        "ticks_planned": n_ticks,
        "sim_time": float(trace["time"].iloc[-1]) if len(trace) else 0.0,
        "control_rate": 1.0 / world.arm_dt,
        "wall_s": wall,
        "world_s": t_world,
        "build_s": t_build,
        "solve_s": t_solve,
        "fidelity_s": t_fid,
        "harness_s": max(0.0, wall - t_world - t_build - t_solve - t_fid),
    }
    row["harness_overhead"] = row["harness_s"] / max(1e-12, t_world + t_build + t_solve)
    if len(trace) > 1:
        row.update(compute_metrics(trace, kinds, lower, upper))
    if status != "ok":
        row["success"] = False
    warn = world.warnings()
    row["mujoco_warnings"] = int(sum(warn.values()))
    return RunResult(row=row, trace=trace)


def _grasp_rot(params: Any) -> np.ndarray:
    """Rotation of the grasp frame in the object frame (from its rotation vector)."""
    w = np.asarray(getattr(params, "grasp_rotation", (0.0, 0.0, 0.0)), dtype=float)
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(th) * kx + (1.0 - math.cos(th)) * (kx @ kx)


def _grasp_world(truth: Any, params: Any) -> np.ndarray:
    off = np.asarray(getattr(params, "grasp_offset", (0.0, 0.0, -0.125)), dtype=float)
    return truth.object_position + truth.object_rotation @ off
