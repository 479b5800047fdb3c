"""One closed-loop run: (scenario, method, seed) -> trace and metrics row.

Per arm tick (section 4.4 of the paper; DESIGN.md section 2):

1. the episode builds the Stack from the *estimated* state (encoders, navigation, vision);
2. the runner calls ``method.solve(stack)``, the only timed call (``perf_counter_ns`` and
   the thread's CPU time);
3. qdot goes to the arm servos every arm tick; v goes to the vehicle controller on vehicle
   ticks only (10 Hz) and is held in between, so centralized methods live under the same
   multi-rate constraint as the DP coordinator;
4. the episode advances one arm period and reports its physical health.

The runner knows no scenario and no method by name: a :class:`RunSpec` carries the resolved
scenario (:class:`bench.contract.RunScenario`, which opens the episode) and the resolved
method (:class:`bench.registry.MethodSpec`). A method that raises, returns a malformed or
non-finite command, or reports failure, and a simulation that becomes physically unsound,
end the run with status ``failed`` and the reason; the sweep goes on.
"""

from __future__ import annotations

import json
import math
import operator
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from bench import registry
from bench.anatomy import JumpRecorder, anatomy
from bench.anatomy import summary as anatomy_summary
from bench.contract import GATHER_KEY, Command, Method, Oracle, Stack
from bench.metrics import compute_metrics
from bench.overrides import to_plain
from bench.registry import MethodSpec
from bench.scenario import Episode, RunScenario

TickCallback = Callable[[Episode, Command, float], None]
"""``on_tick(episode, command, time)`` of :func:`run`: called after each step [s]."""

TIMING_COLUMNS = ("solve_ns", "solve_cpu_ns", "build_ns")
"""Trace columns that differ between identical runs (excluded from determinism checks)."""

DEFAULT_ORACLE = "lexicographic"


def slug(text: str) -> str:
    """File-system-safe form of a method name (the run id's method part)."""
    keep = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in text)
    return keep.strip("_") or "method"


@dataclass(frozen=True)
class RunSpec:
    """What to run, resolved and validated (picklable: it travels to worker processes).

    Attributes:
        suite: suite name (for the results table).
        scenario: the scenario resolved for this run (world, objectives, priorities,
            duration), from ``ScenarioPlugin.resolve``.
        method: the method resolved with its validated parameters.
        seed: run seed (world disturbances, sensor noise, randomized scenarios).
        fidelity_every: sample the priority-fidelity gap every this many vehicle ticks
            (0 disables it).
        oracle: registry name of the fidelity oracle.
        time_limit: wall-clock limit of the run [s] (enforced by the executor).
        anatomy: explain the run's largest command steps after it (:mod:`bench.anatomy`).
    """

    suite: str
    scenario: RunScenario
    method: MethodSpec
    seed: int = 0
    fidelity_every: int = 10
    oracle: str = DEFAULT_ORACLE
    time_limit: float = 600.0
    anatomy: bool = True

    @classmethod
    def create(
        cls,
        suite: str,
        scenario: str,
        method: str,
        seed: int = 0,
        *,
        method_params: Mapping[str, Any] | None = None,
        world: Mapping[str, Any] | None = None,
        objectives: Mapping[str, Any] | None = None,
        priorities: Mapping[str, Any] | None = None,
        duration: float | None = None,
        fidelity_every: int = 10,
        time_limit: float = 600.0,
        anatomy: bool = True,
    ) -> RunSpec:
        """Resolve names through the registries (validation errors raise here)."""
        sc = registry.get_scenario(scenario).resolve(
            seed, world=world, objectives=objectives, priorities=priorities, duration=duration
        )
        return cls(
            suite=suite,
            scenario=sc,
            method=registry.resolve_method(method, method_params),
            seed=seed,
            fidelity_every=fidelity_every,
            time_limit=time_limit,
            anatomy=anatomy,
        )

    @property
    def method_slug(self) -> str:
        """File-system-safe method identifier."""
        return slug(self.method.name)

    @property
    def run_id(self) -> str:
        """Stable identifier, also the relative path of the run's files."""
        return f"{self.suite}__{self.scenario.name}__{self.method_slug}__seed{self.seed}"

    def key(self) -> dict[str, Any]:
        """The columns that identify the run in the results table."""
        return {
            "suite": self.suite,
            "scenario": self.scenario.name,
            "method": self.method.name,
            "seed": self.seed,
        }

    def settings(self) -> dict[str, Any]:
        """Everything that determines the run's result (for hashing)."""
        return {
            "suite": self.suite,
            "scenario": self.scenario.settings(),
            "method": self.method.name,
            "method_base": self.method.base,
            "method_params": to_plain(dict(self.method.user_params)),
            "seed": self.seed,
            "fidelity_every": self.fidelity_every,
            "oracle": self.oracle if self.fidelity_every > 0 else "",
        }


@dataclass
class RunResult:
    """A finished (or failed) run: one results row and its trace."""

    row: dict[str, Any]
    trace: pd.DataFrame


def _objective_summary(stack: Stack) -> dict[str, float]:
    """Every objective's value (one row) or the norm of its vector, by name."""
    out: dict[str, float] = {}
    for o in stack.objectives():
        v = o.value
        out[o.name] = float(v[0]) if len(v) == 1 else math.sqrt(float(v @ v))
    return out


class ObjectiveSummary:
    """The trace's ``obj/<name>`` columns of one tick: :func:`_objective_summary`'s numbers.

    On the Stack builder's Stacks (a :data:`bench.contract.GATHER_KEY` entry: every value
    a view of one buffer) the numbers are read from that buffer by offsets kept while the
    entry's structure tokens are the same objects; offsets are accepted only after they
    reproduced the direct summary exactly, keys and order included (a NaN or a value that
    is not a view of the buffer keeps the direct path). Same numbers, about a quarter of
    the cost (the objectives' tuple and a numpy scalar per objective were most of it).
    """

    def __init__(self) -> None:
        self._tokens: tuple[object, ...] = ()
        self._plan: list[tuple[str, int, int]] | None = None
        self._keys: dict[str, str] = {}

    def __call__(self, stack: Stack) -> dict[str, float]:
        entry = stack.__dict__.get(GATHER_KEY)
        tokens: tuple[object, ...] = ()
        if entry is not None:
            tokens = tuple(t[0] for t in entry[2].values())
            plan = self._plan
            if plan is not None and len(tokens) == len(self._tokens):
                if all(map(operator.is_, tokens, self._tokens)):
                    return _from_buffer(entry[0], plan)
        keys = self._keys
        out: dict[str, float] = {}
        for name, val in _objective_summary(stack).items():
            key = keys.get(name)
            if key is None:
                key = keys[name] = f"obj/{name}"
            out[key] = val
        self._plan = None
        if entry is not None:
            plan = _buffer_plan(stack, entry[0], keys)
            if plan is not None and list(_from_buffer(entry[0], plan).items()) == list(out.items()):
                self._tokens, self._plan = tokens, plan
        return out


def _buffer_plan(
    stack: Stack, buf: np.ndarray, keys: dict[str, str]
) -> list[tuple[str, int, int]] | None:
    """``(key, offset, rows)`` of every objective's value in ``buf``, or None when one is
    not a contiguous view of it."""
    plan = []
    start = buf.__array_interface__["data"][0]
    owner = buf if buf.base is None else buf.base
    for o in stack.objectives():
        v = o.value
        if not (isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype == buf.dtype):
            return None
        if v.base is not owner or (len(v) > 1 and v.strides != (8,)):
            return None
        off, rem = divmod(v.__array_interface__["data"][0] - start, 8)
        if rem or off < 0 or off + len(v) > len(buf):
            return None
        plan.append((keys[o.name], off, len(v)))
    return plan


def _from_buffer(buf: np.ndarray, plan: list[tuple[str, int, int]]) -> dict[str, float]:
    """The summary from ``buf`` by a plan of :func:`_buffer_plan` (later duplicates of a key
    overwrite its value in place, as in the direct summary)."""
    vals = buf.tolist()
    out: dict[str, float] = {}
    for key, i, m in plan:
        if m == 1:
            out[key] = vals[i]
        else:
            v = buf[i : i + m]  # the objective's own view: the same dot product, bit for bit
            out[key] = math.sqrt(v.dot(v))  # numpy's DOUBLE_dot, as v @ v, with less dispatch
    return out


class Recorder:
    """Accumulates trace rows as lists of floats; builds the DataFrame once at the end."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)

    def frame(self) -> pd.DataFrame:
        """The rows as columns, NaN where a row lacks a key, columns in first-seen order.

        Rows with the same keys in the same order (a run has a few such groups: the ticks
        with and without a fidelity sample) are transposed group by group with ``zip``
        instead of one dictionary lookup per cell; the lists handed to pandas hold the very
        objects recorded, so the frame is the same (0.58 -> 0.42 s for a 60 s run here).
        """
        rows = self.rows
        if not rows:
            return pd.DataFrame({"time": np.zeros(0)})
        n = len(rows)
        groups: dict[tuple[str, ...], list[int]] = {}
        for i, r in enumerate(rows):
            groups.setdefault(tuple(r), []).append(i)
        keys: dict[str, None] = {}
        for kt in groups:
            keys.update(dict.fromkeys(kt))
        cols: dict[str, Any] = {}
        for kt, idx in groups.items():
            block = zip(*[rows[i].values() for i in idx], strict=True)
            if len(idx) == n:
                cols.update(zip(kt, map(list, block), strict=True))
                continue
            at = np.asarray(idx)
            for k, values in zip(kt, block, strict=True):
                col = cols.get(k)
                if col is None:
                    col = cols[k] = np.full(n, math.nan, dtype=object)
                col[at] = np.fromiter(values, dtype=object, count=len(idx))
        return pd.DataFrame({k: c if isinstance(c, list) else c.tolist() for k, c in cols.items()})


def for_method(stack: Stack, method: Method) -> Stack:
    """The Stack a method sees: without objectives leaving the current action, unless the
    method handles task transitions itself (``Method.transitions``)."""
    return stack if method.transitions else current_action(stack)


def current_action(stack: Stack) -> Stack:
    """The Stack of the current action's hierarchy: without the objectives mapped to False
    in ``Stack.in_action`` (also what the fidelity oracle solves)."""
    flags = stack.in_action
    if flags is None or all(flags.values()):
        return stack

    def keep(levels: Any) -> Any:
        if levels is None:
            return None
        out = []
        for lv in levels:
            objs = tuple(o for o in lv.objectives if flags.get(o.name, True))
            if objs:
                out.append(lv if len(objs) == len(lv.objectives) else type(lv)(lv.name, objs))
        return tuple(out)

    return Stack(
        levels=keep(stack.levels),
        n_arm=stack.n_arm,
        n_vehicle=stack.n_vehicle,
        dt=stack.dt,
        vehicle_tick=stack.vehicle_tick,
        v_measured=stack.v_measured,
        v_held=stack.v_held,
        time=stack.time,
        arm_levels=keep(stack.arm_levels),
        vehicle_levels=keep(stack.vehicle_levels),
        scene=stack.scene,
        in_action=None,
        validate=False,
    )


class Fidelity:
    """Priority-fidelity sampling: the signed per-level residual gap to the oracle.

    Every oracle answer carries its own verification; an unverified answer is counted
    (``fidelity_unverified``) and gives no gap, so it is never used as exact. A negative
    gap (the method beat the oracle on a level) is kept: it is a finding about the oracle.
    """

    def __init__(self, name: str, every: int) -> None:
        self.every = every
        self.oracle: Oracle | None = None
        self.status = "off"
        self.samples = 0
        self.unverified = 0
        self.reasons: dict[str, int] = {}
        self.seconds = 0.0
        self._seen = 0
        if every > 0:
            try:
                self.oracle = registry.get_oracle(name)
                self.status = name
            except registry.UnknownNameError as exc:
                self.status = f"unavailable: {exc}"

    def sample(self, stack: Stack, y: np.ndarray, row: dict[str, Any]) -> None:
        """On vehicle ticks, every ``every``-th one: add ``fid/<level>`` gaps to ``row``
        (on the current action's hierarchy, :func:`current_action`)."""
        if self.oracle is None or not stack.vehicle_tick:
            return
        self._seen += 1
        if (self._seen - 1) % self.every:
            return
        stack = current_action(stack)
        t0 = time.perf_counter()
        ans = self.oracle.answer(stack)
        self.samples += 1
        if ans.verified:
            mine = self.oracle.residuals(stack, y)
            for lv, b, m in zip(stack.levels, ans.residuals, mine, strict=True):
                row[f"fid/{lv.name}"] = float(m) - float(b)
        else:
            self.unverified += 1
            self.reasons[ans.reason] = self.reasons.get(ans.reason, 0) + 1
        self.seconds += time.perf_counter() - t0

    def columns(self) -> dict[str, Any]:
        worst = max(self.reasons, key=self.reasons.__getitem__) if self.reasons else ""
        return {
            "fidelity_oracle": self.status,
            "fidelity_samples": self.samples,
            "fidelity_unverified": self.unverified,
            "fidelity_unverified_reason": worst,
        }


def _timed_solve(method: Method, stack: Stack) -> tuple[Command, int, int]:
    """``method.solve(stack)`` with its wall and thread-CPU times [ns].

    The wall clock is read inside the CPU clock: a thread-CPU reading is a system call of
    about 2.3 us here (a wall reading 0.3 us), and with the two inside the wall window every
    solve time carried about 4.6 us that were the clocks'."""
    c0 = time.thread_time_ns()
    t0 = time.perf_counter_ns()
    try:
        cmd = method.solve(stack)
    finally:
        t1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
    return cmd, t1 - t0, c1 - c0


def _failure_text(exc: BaseException) -> str:
    last = traceback.format_exc(limit=3).strip().splitlines()[-1]
    return f"{type(exc).__name__}: {exc} | {last}"


class _Loop:
    """State of one run's control loop (kept small so :func:`run` reads as the algorithm)."""

    def __init__(self, spec: RunSpec, method: Method, episode: Episode) -> None:
        self.spec, self.method, self.episode = spec, method, episode
        self.rec = Recorder()
        self.status, self.reason = "ok", ""
        self.kinds: dict[str, str] = {}
        self.bounds: dict[str, tuple[float, float]] = {}
        self.fidelity = Fidelity(spec.oracle, spec.fidelity_every)
        self.t_world = self.t_build = self.t_solve = 0.0
        self.build_ns = 0
        self.v_held = np.zeros(episode.n_vehicle)
        self.jumps = JumpRecorder()
        self.summary = ObjectiveSummary()
        self._key_cache: tuple[list[str], list[tuple[str, str]], dict[str, str]] | None = None

    def fail(self, reason: str) -> None:
        self.status, self.reason = "failed", reason

    def tick(self, k: int, on_tick: TickCallback | None) -> bool:
        """One control tick; False when the run must stop."""
        ep, method = self.episode, self.method
        vt = ep.is_vehicle_tick()
        tb = time.perf_counter()
        try:
            full = ep.build_stack(self.v_held)
        except (ValueError, ArithmeticError) as exc:
            self.fail(f"stack build failed at step {k}: {exc}")
            return False
        stack = for_method(full, method)
        self.build_ns = int((time.perf_counter() - tb) * 1e9)
        self.t_build += self.build_ns * 1e-9
        if k == 0:
            method.setup(stack)
            for o in full.objectives():
                self.kinds[o.name] = o.kind
                self.bounds[o.name] = (o.bound, o.band)
        try:
            cmd, dt_ns, cpu_ns = _timed_solve(method, stack)
        except Exception as exc:  # recorded as the run's failure with its traceback line
            self.fail(f"exception at step {k}: {_failure_text(exc)}")
            return False
        self.t_solve += dt_ns * 1e-9
        if not isinstance(cmd, Command):
            self.fail(f"solve returned {type(cmd).__name__}, not a Command")
            return False
        cmd = cmd.check(stack)
        if not cmd.ok:
            self.fail(f"method failure at step {k}: {cmd.reason}")
            return False
        if vt:
            self.v_held = np.asarray(cmd.v, dtype=float).copy()
        self.jumps.add(k, stack, cmd)
        self.record(full, cmd, vt, dt_ns, cpu_ns)
        tw = time.perf_counter()
        ep.step(cmd.qdot, cmd.v if vt else None)
        health = ep.health()
        self.t_world += time.perf_counter() - tw
        if health:
            self.fail(f"physically unsound at step {k}: {health}")
            return False
        if on_tick is not None:
            on_tick(ep, cmd, ep.time)
        return True

    def record(self, stack: Stack, cmd: Command, vt: bool, dt_ns: int, cpu_ns: int) -> None:
        ep = self.episode
        tw = time.perf_counter()
        truth = ep.observe()
        self.t_world += time.perf_counter() - tw
        row: dict[str, Any] = {"time": ep.time, "vehicle_tick": vt}
        qkeys, vkeys, dkeys = self._keys(stack.n_arm)
        qdot = np.asarray(cmd.qdot, dtype=float).tolist()  # Python floats, one call
        row.update(zip(qkeys, qdot, strict=True))
        v_held = self.v_held.tolist()
        v_meas = np.asarray(stack.v_measured, dtype=float).tolist()
        for j, (kc, km) in enumerate(vkeys):
            row[kc] = v_held[j]
            row[km] = v_meas[j]
        row.update(truth)
        row.update(self.summary(stack))
        row["solve_ns"] = dt_ns
        row["solve_cpu_ns"] = cpu_ns
        row["build_ns"] = self.build_ns
        for key, val in cmd.diagnostics.items():
            dk = dkeys.get(key)
            if dk is None:
                dk = dkeys[key] = f"diag/{key}"
            row[dk] = float(val)
        if self.fidelity.oracle is not None and stack.vehicle_tick:  # sample's own test
            self.fidelity.sample(stack, cmd.y, row)
        self.rec.add(row)

    def _keys(self, n_arm: int) -> tuple[list[str], list[tuple[str, str]], dict[str, str]]:
        """The trace keys of the commands (made once per run) and of the diagnostics."""
        if self._key_cache is None or len(self._key_cache[0]) != n_arm:
            names = self.episode.twist_names
            self._key_cache = (
                [f"qdot_cmd/q{j + 1}" for j in range(n_arm)],
                [(f"v_cmd/{x}", f"v_meas/{x}") for x in names],
                {},
            )
        return self._key_cache


def run(spec: RunSpec, on_tick: TickCallback | None = None) -> RunResult:
    """Execute one run in this process and compute its metrics.

    Never raises for a method failure: the row's ``status`` is ``failed`` with a reason.
    The method is constructed here, once per run (its parameters were validated when the
    spec was resolved).

    Args:
        spec: what to run.
        on_tick: optional ``on_tick(episode, command, time)`` called after each step with
            the command just applied and the new simulation time [s] (videos,
            :mod:`bench.render`); it must not change the episode.
    """
    method = spec.method.make()
    t_wall0 = time.perf_counter()
    episode = spec.scenario.open(spec.seed)
    loop = _Loop(spec, method, episode)
    n_ticks = round(spec.scenario.duration / episode.arm_dt)
    for k in range(n_ticks):
        if not loop.tick(k, on_tick):
            break
    wall = time.perf_counter() - t_wall0
    trace = _trace(loop)
    row = _result_row(spec, loop, trace, n_ticks, wall)
    if spec.anatomy:
        row.update(_anatomy(spec, loop))
    return RunResult(row=row, trace=trace)


def _anatomy(spec: RunSpec, loop: _Loop) -> dict[str, Any]:
    """The largest steps explained (after the run; timed as ``anatomy_s``)."""
    t0 = time.perf_counter()
    oracle = loop.fidelity.oracle
    if oracle is None:
        try:
            oracle = registry.get_oracle(spec.oracle)
        except registry.UnknownNameError:
            oracle = None
    entries = anatomy(loop.jumps, spec.method.make, oracle)
    out: dict[str, Any] = {
        "initial_step_qdot": loop.jumps.initial_step,
        "jump_anatomy": json.dumps(entries, default=float),
        **anatomy_summary(entries),
    }
    out["anatomy_s"] = time.perf_counter() - t0
    return out


def _trace(loop: _Loop) -> pd.DataFrame:
    trace = loop.rec.frame()
    for name, (b, band) in loop.bounds.items():
        if f"obj/{name}" in trace:
            trace[f"bound/{name}"] = b
            trace[f"band/{name}"] = band
    if len(trace):
        lower, upper = loop.episode.joint_limits()
        for j in range(len(lower)):
            trace[f"stop_lower/q{j + 1}"] = float(lower[j])
            trace[f"stop_upper/q{j + 1}"] = float(upper[j])
    return trace


def _result_row(
    spec: RunSpec, loop: _Loop, trace: pd.DataFrame, n_ticks: int, wall: float
) -> dict[str, Any]:
    fid = loop.fidelity
    busy = loop.t_world + loop.t_build + loop.t_solve
    row: dict[str, Any] = {
        **spec.key(),
        "status": loop.status,
        "reason": loop.reason,
        "family": loop.method.family,
        "centralized": bool(loop.method.centralized),
        "method_base": spec.method.base,
        "method_params": json.dumps(to_plain(dict(spec.method.user_params)), sort_keys=True),
        "ticks": len(trace),
        "ticks_planned": n_ticks,
        "sim_time": float(trace["time"].iloc[-1]) if len(trace) else 0.0,
        "control_rate": 1.0 / loop.episode.arm_dt,
        "wall_s": wall,
        "world_s": loop.t_world,
        "build_s": loop.t_build,
        "solve_s": loop.t_solve,
        "fidelity_s": fid.seconds,
        "harness_s": max(0.0, wall - busy - fid.seconds),
    }
    row["harness_overhead"] = row["harness_s"] / max(1e-12, busy)
    row.update(fid.columns())
    if len(trace) > 1:
        lower, upper = loop.episode.joint_limits()
        row.update(compute_metrics(trace, loop.kinds, lower, upper))
    if loop.status != "ok":
        row["success"] = False
    row["mujoco_warnings"] = int(sum(loop.episode.warnings().values()))
    return row
