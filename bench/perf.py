"""Speed figures of the benchmark: ``python -m bench perf`` (also ``make perf``).

Sections (``--sections``, default all), each printed and written to the JSON file:

Scenarios and methods come from the registries: the first scenario tagged ``perf``
(``paper_sim``) gives the Stack and the closed-loop figures, the first tagged ``perf_world``
(``harbour``) the world figure, and ratios are against the first method tagged
``perf_reference`` (``simetti``). A method states its own target as ``perf_target_us``.

- ``methods``: solve time of every method on the perf scenario's Stack at its start state,
  median and p99 [us] and the ratio to the reference method. Methods take turns in blocks
  in one process, so drifts of the host's speed hit all of them alike; ratios are the
  comparable figures. A short calibration probe (a fixed numpy workload) is timed before
  and after and recorded with the results.
- ``stack``: building the full Stack (kinematics and every objective) from an estimate
  along a closed-loop run [us]; target <= 100 us median.
- ``world``: 60 s of the world scenario with fixed commands, sensing and disturbances on;
  target real-time factor >= 30 (<= 2 s wall).
- ``run``: one 60 s closed-loop run of the perf scenario with the reference method: wall
  time (target <= 2 s), the harness's share beyond world stepping, Stack building and
  solve (target <= 10 %), and one control tick (Stack build and solve, from the run's
  trace) median and p99 [us] (target <= 60 us median).
- ``cost``: median solve time of every method on synthetic stacks with the paper's
  structure (:func:`scaled_specs`), growing the number of levels (5, 10, 20, 40 at 11
  columns) and of columns (11, 20, 40 at 10 levels), with the fitted growth exponent
  (slope of log time against log size) per method; each point's repeats are cut to a
  0.5 s budget (:data:`COST_BUDGET_S`, at least 5) and recorded.

Everything runs in this process with one BLAS thread. No timed unit test checks these.
Options are checked before anything runs (``--methods`` names resolved, ``--repeats`` and
``--block`` in [1, 1000000], the ``--json`` file writable): a bad one is one line and exit
code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bench import registry
from bench.contract import Command, Stack
from bench.options import OneLineParser, OptionError, check_out_file, option_type
from bench.scenario import Episode
from bench.testing import LevelSpec, paper_like_specs, random_stack

PERF_SCENARIO_TAG = "perf"
"""The Stack and closed-loop figures use the first scenario with this tag (``paper_sim``)."""
WORLD_SCENARIO_TAG = "perf_world"
"""The world figure steps the first scenario with this tag (sensing and disturbances on)."""
REFERENCE_TAG = "perf_reference"
"""Ratios are given against the first method with this tag (``simetti``)."""


REFERENCE_PERF = Path(__file__).resolve().parent.parent / "results" / "perf.json"
"""The committed perf figures (``make bench``), printed beside new ones."""
BUSY_FACTOR = 1.5
"""A calibration probe this many times the reference host's marks this host as busy."""


def reference_figures() -> dict[str, Any]:
    try:
        data = json.loads(REFERENCE_PERF.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def reference_method() -> str:
    names = registry.method_names(REFERENCE_TAG)
    return names[0] if names else registry.method_names()[0]


def _scenario(tag: str) -> str:
    found = list(registry.scenarios(tag))
    if not found:
        raise registry.UnknownNameError(f"no scenario is tagged {tag!r}")
    return found[0]


def target_us(name: str) -> float | None:
    """The method's own median solve-time target on the perf Stack [us], if it states one."""
    try:
        cls = registry.resolve_method(name).cls()
    except (registry.UnknownMethodError, ValueError):
        return None
    return getattr(cls, "perf_target_us", None)


def default_stack() -> Stack:
    """A synthetic paper-sized stack: ``random_stack(default_rng(0), paper_like_specs())``."""
    return random_stack(np.random.default_rng(0), paper_like_specs())


def _episode(tag: str = PERF_SCENARIO_TAG) -> Episode:
    return registry.get_scenario(_scenario(tag)).resolve(0).open(0)


def paper_stack(vehicle_tick: bool = True) -> Stack:
    """The Stack of the perf scenario (``paper_sim``) at its start state, built like a run's."""
    ep = _episode()
    stack = ep.build_stack(np.zeros(ep.n_vehicle))
    if stack.vehicle_tick == vehicle_tick:
        return stack
    return Stack(**{**{f: getattr(stack, f) for f in _STACK_FIELDS}, "vehicle_tick": vehicle_tick})


_STACK_FIELDS = (
    "levels n_arm n_vehicle dt vehicle_tick v_measured v_held time arm_levels vehicle_levels "
    "scene in_action"
).split()


def time_stack_build(n: int = 3000) -> dict[str, Any]:
    """Median and p99 [us] of building the Stack from the estimates of a closed-loop run."""
    ep = _episode()
    method = registry.resolve_method(reference_method()).make()
    v_held = np.zeros(ep.n_vehicle)
    times = np.empty(n)
    for k in range(n):
        vt = ep.is_vehicle_tick()
        t0 = time.perf_counter_ns()
        stack = ep.build_stack(v_held)
        times[k] = time.perf_counter_ns() - t0
        if k == 0:
            method.setup(stack)
        cmd = method.solve(stack)
        if vt:
            v_held = cmd.v
        ep.step(cmd.qdot, cmd.v if vt else None)
    t = times[50:] / 1e3
    return {
        "median_us": float(np.median(t)),
        "p99_us": float(np.percentile(t, 99)),
        "builds": len(t),
        "target_us": 100.0,
    }


def time_world(duration: float = 60.0) -> dict[str, Any]:
    """60 s of the world scenario (sensing and disturbances on) with fixed commands:
    stepping, estimate and truth at every control tick, as the harness does."""
    ep = _episode(WORLD_SCENARIO_TAG)
    qdot = np.array([0.01, -0.005, 0.0, 0.005, 0.0, 0.0, 0.02])
    v = np.zeros(ep.n_vehicle)
    v[0] = 0.05
    n = round(duration / ep.arm_dt)
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        vt = ep.is_vehicle_tick()
        ep.step(qdot, v if vt else None)
        ep.observe()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {
        "wall_s": wall,
        "rtf": duration / wall,
        "rtf_cpu": duration / max(cpu, 1e-9),
        "target_rtf": 30.0,
    }


TARGET_TICK_US = 60.0
"""One whole control tick (kinematics, every objective, Stack, solve) along a run [us]."""
TARGET_RUN_WALL_S = 2.0
"""A 60 s closed-loop run of the perf scenario with the reference method, wall [s]."""
TARGET_HARNESS_SHARE = 0.10
"""The harness's time beyond world, Stack and solve, as a share of those three."""


def time_run() -> dict[str, Any]:
    """One 60 s closed-loop run of the perf scenario with the reference method."""
    from bench.runner import RunSpec, run

    scen, ref = _scenario(PERF_SCENARIO_TAG), reference_method()
    run(RunSpec.create("perf", scen, ref, duration=0.5))
    res = run(RunSpec.create("perf", scen, ref))
    r = res.row
    tick_ns = res.trace["build_ns"].to_numpy(float) + res.trace["solve_ns"].to_numpy(float)
    return {
        k: r[k]
        for k in (
            "wall_s",
            "world_s",
            "build_s",
            "solve_s",
            "harness_s",
            "harness_overhead",
            "status",
        )
    } | {
        "tick_median_us": float(np.median(tick_ns) / 1e3),
        "tick_p99_us": float(np.percentile(tick_ns, 99) / 1e3),
        "target_tick_us": TARGET_TICK_US,
        "target_wall_s": TARGET_RUN_WALL_S,
        "target_overhead": TARGET_HARNESS_SHARE,
        "scenario": scen,
        "method": ref,
    }


def calibration_probe(repeats: int = 2000) -> float:
    """Median time [us] of a fixed small workload (11x11 matmul + solve) on this host."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((11, 11)) + 11 * np.eye(11)
    b = rng.standard_normal(11)
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter_ns()
        np.linalg.solve(a @ a.T, b)
        times[k] = time.perf_counter_ns() - t0
    return float(np.median(times) / 1e3)


def time_methods(
    stack: Stack, names: Sequence[str], repeats: int = 2000, warmup: int = 20, block: int = 20
) -> list[dict[str, Any]]:
    """Time ``solve`` of each method on ``stack``, interleaved in blocks.

    Methods take turns in blocks of ``block`` consecutive calls, so a drift of the host's
    speed hits all of them alike while each call runs with the method's own data in cache
    (as in a run, where one method solves every tick); ``block=1`` is strict round-robin,
    which charges each method for the cache misses its neighbours cause.

    Args:
        stack: the Stack every method solves.
        names: method names or specs.
        repeats: timed calls per method.
        warmup: untimed calls per method after ``setup``.
        block: consecutive calls of one method per turn.

    Returns:
        One record per method: name, median_us, p99_us, min_us, ok (of the last solve),
        ratio_to_reference (median / the reference method's, NaN if it is not timed),
        calibration_us (probe before and after, averaged), repeats.
    """
    methods = {}
    failed: dict[str, str] = {}  # a method that raised: its reason; the others go on
    for name in names:
        try:
            m = registry.resolve_method(name).make()
            m.setup(stack)
            for _ in range(warmup):
                m.solve(stack)
        except Exception as exc:
            failed[name] = _raised(exc)
            continue
        methods[name] = m
    probe_before = calibration_probe()
    times = {name: np.empty(repeats) for name in methods}
    ok = dict.fromkeys(methods, True)
    clock = time.perf_counter_ns
    block = max(1, min(int(block), repeats))
    for k0 in range(0, repeats, block):
        for name, m in list(methods.items()):
            tt = times[name]
            try:
                for k in range(k0, min(k0 + block, repeats)):
                    t0 = clock()
                    cmd = m.solve(stack)
                    tt[k] = clock() - t0
            except Exception as exc:
                failed[name] = _raised(exc)
                del methods[name], times[name]
                continue
            ok[name] = cmd.ok
    probe = 0.5 * (probe_before + calibration_probe())
    med = {n: float(np.median(t) / 1e3) for n, t in times.items()}
    ref = med.get(reference_method(), float("nan"))
    rows = [
        {
            "name": n,
            "median_us": med[n],
            "p99_us": float(np.percentile(t, 99) / 1e3),
            "min_us": float(t.min() / 1e3),
            "ok": bool(ok[n]),
            "ratio_to_reference": med[n] / ref,
            "calibration_us": probe,
            "repeats": repeats,
        }
        for n, t in times.items()
    ]
    nan = float("nan")
    return rows + [
        {
            "name": n,
            "median_us": nan,
            "p99_us": nan,
            "min_us": nan,
            "ok": False,
            "reason": why,
            "ratio_to_reference": nan,
            "calibration_us": probe,
            "repeats": 0,
        }
        for n, why in failed.items()
    ]


def _raised(exc: Exception) -> str:
    """A method's exception as a perf failure reason (one line)."""
    return f"raised {type(exc).__name__}: {' '.join(str(exc).split())}"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The records as a fixed-width text table."""
    ref = reference_method()
    lines = [f"{'method':<24} {'median us':>10} {'p99 us':>10} {'x ' + ref:>12} {'ok':>4}"]
    for r in sorted(rows, key=lambda r: (math.isnan(r["median_us"]), r["median_us"])):
        lines.append(
            f"{r['name']:<24} {r['median_us']:>10.1f} {r['p99_us']:>10.1f} "
            f"{r['ratio_to_reference']:>12.2f} {'yes' if r['ok'] else 'no':>4}"
        )
    lines += [f"failed: {r['name']}: {r['reason']}" for r in rows if r.get("reason")]
    if rows:
        probe = rows[0]["calibration_us"]
        lines.append(f"calibration probe: {probe:.2f} us")
        figures = reference_figures()
        ref_probe = (figures.get("methods") or [{}])[0].get("calibration_us")
        if ref_probe:
            lines[-1] += f" (reference results: {ref_probe:.2f} us)"
            if probe > BUSY_FACTOR * ref_probe:
                lines.append(
                    f"warning: the calibration probe is {probe / ref_probe:.1f}x the reference "
                    "host's: this host looks busy, so absolute times are inflated and targets "
                    "may fail for that reason; ratios measured in this run still compare"
                )
        previous = {r["name"]: r["median_us"] for r in figures.get("methods") or []}
        if previous:
            lines.append(
                "previous committed medians [us]: "
                + ", ".join(
                    f"{n} {previous[n]:.1f}"
                    for n in sorted(previous)
                    if n in {r["name"] for r in rows}
                )
            )
    return "\n".join(lines)


def scaled_specs(levels: int, n_arm: int) -> list[LevelSpec]:
    """The paper's structure grown to ``levels`` levels over ``n_arm`` arm columns.

    The joint limits of every arm joint (2 n_arm rows, rank n_arm) on top; then scalar
    inequalities alternating between vehicle and arm objectives (as the camera,
    manipulability and elbow levels); then the end-effector position and attitude (3 + 3
    rows) and the vehicle-motion level (4 rows) last, as in section 4.5.
    """
    if levels < 4:
        raise ValueError(
            f"levels must be >= 4 (limits, ee position, ee attitude, vehicle), got {levels}"
        )
    middle = [
        LevelSpec(rows=1, kind=("upper", "lower")[i % 2], columns=("vehicle", "arm")[i % 2])
        for i in range(levels - 4)
    ]
    return [
        LevelSpec(rows=2 * n_arm, rank=n_arm, kind="mixed", columns="arm"),
        *middle,
        LevelSpec(rows=3, kind="equality"),
        LevelSpec(rows=3, kind="equality"),
        LevelSpec(rows=4, kind="equality", columns="vehicle"),
    ]


COST_LEVELS = (5, 10, 20, 40)
COST_COLUMNS = (11, 20, 40)
"""Problem sizes of the cost curves: levels at 11 columns, columns at 10 levels (a 4-DOF
vehicle with 7, 16 and 36 arm joints: one to about five arms)."""


def _fit(sizes: Sequence[float], times: Sequence[float]) -> float:
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(times, float))
    ok = np.isfinite(y)
    return float(np.polyfit(x[ok], y[ok], 1)[0]) if ok.sum() >= 2 else float("nan")


COST_BUDGET_S = 0.5
"""Timed wall per (method, size) point of the cost curves: a point's repeats are cut to fit
it (never below :data:`COST_MIN_REPEATS`; a first call longer than the budget for those is
the point itself, one repeat), so that the slowest methods at 40 levels cost one solve, not
minutes (weighted_qp's slack form ran over 10 minutes per variant at 20 fixed repeats). Each
point's repeat count is recorded beside its median."""

COST_MIN_REPEATS = 5


def _cost_point(stack: Stack, name: str, repeats: int) -> tuple[float, int, str]:
    """Median solve time [us] (NaN when the last solve failed), the repeats it took and the
    failed solve's reason ("" when it solved).

    A first call over ``COST_BUDGET_S * COST_MIN_REPEATS`` is the point itself (1 repeat):
    weighted_qp's slack form at 40 levels took over 2 minutes a solve here.
    """
    try:
        return _timed_point(stack, name, repeats)
    except Exception as exc:  # a method that raises: its point failed, the others go on
        return float("nan"), 0, _raised(exc)


def _timed_point(stack: Stack, name: str, repeats: int) -> tuple[float, int, str]:
    """:func:`_cost_point` for a method that does not raise."""
    m = registry.resolve_method(name).make()
    m.setup(stack)
    t0 = time.perf_counter()
    cmd = m.solve(stack)  # first call: caches, warm starts
    first = time.perf_counter() - t0
    if first > COST_BUDGET_S * COST_MIN_REPEATS:
        return (first * 1e6 if cmd.ok else float("nan")), 1, _reason(cmd)
    t0 = time.perf_counter()
    m.solve(stack)
    single = time.perf_counter() - t0
    reps = int(min(repeats, max(COST_MIN_REPEATS, COST_BUDGET_S / max(single, 1e-9))))
    times = np.empty(reps)
    clock = time.perf_counter_ns
    for k in range(reps):  # the same instance, consecutive calls (time_methods' one block)
        t0 = clock()
        cmd = m.solve(stack)
        times[k] = clock() - t0
    return (float(np.median(times) / 1e3) if cmd.ok else float("nan")), reps, _reason(cmd)


def _reason(cmd: Command) -> str:
    """A failed Command's reason in one line ("" when it solved)."""
    return "" if cmd.ok else " ".join((cmd.reason or "failed without a reason").split())


def cost_curves(names: Sequence[str], repeats: int = 200) -> dict[str, Any]:
    """Median solve time [us] of every method against the number of levels and of columns,
    on synthetic stacks with the paper's structure, and the fitted growth exponents.

    Each point takes ``repeats`` timed calls, or fewer to fit :data:`COST_BUDGET_S` (at
    least :data:`COST_MIN_REPEATS`); ``levels_repeats`` / ``columns_repeats`` record them.
    """
    rng = np.random.default_rng(0)
    by_levels = {L: random_stack(rng, scaled_specs(L, 7), n_arm=7) for L in COST_LEVELS}
    by_cols = {n: random_stack(rng, scaled_specs(10, n - 4), n_arm=n - 4) for n in COST_COLUMNS}
    out: dict[str, Any] = {
        "levels": list(COST_LEVELS),
        "columns": list(COST_COLUMNS),
        "budget_s": COST_BUDGET_S,
        "calibration_us": calibration_probe(),
        "methods": {},
    }
    for name in names:
        row: dict[str, Any] = {}
        for key, stacks in (("levels", by_levels), ("columns", by_cols)):
            points = [_cost_point(st, name, repeats) for st in stacks.values()]
            row[f"{key}_us"] = [t for t, _, _ in points]
            row[f"{key}_repeats"] = [k for _, k, _ in points]
            row[f"{key}_reasons"] = [why for _, _, why in points]
        row["levels_exponent"] = _fit(COST_LEVELS, row["levels_us"])
        row["columns_exponent"] = _fit(COST_COLUMNS, row["columns_us"])
        out["methods"][name] = row
    return out


def format_cost_table(cc: dict[str, Any]) -> str:
    lv = " ".join(f"{L:>7}L" for L in cc["levels"])
    cols = " ".join(f"{n:>7}c" for n in cc["columns"])
    lines = [f"{'method':<24} {lv} {'exp':>5}  {cols} {'exp':>5}   [median us]"]
    for name, r in sorted(cc["methods"].items(), key=lambda kv: kv[1]["levels_us"][0]):
        a = " ".join(f"{t:>8.1f}" for t in r["levels_us"])
        b = " ".join(f"{t:>8.1f}" for t in r["columns_us"])
        lines.append(
            f"{name:<24} {a} {r['levels_exponent']:>5.2f}  {b} {r['columns_exponent']:>5.2f}"
        )
    failed = cost_failures(cc)
    if failed:
        lines.append("failed points (nan above):")
        lines += [f"  {name} at {size}: {why}" for name, size, why in failed]
    return "\n".join(lines)


def cost_failures(cc: dict[str, Any]) -> list[tuple[str, str, str]]:
    """``(method, size, reason)`` of every failed cost point ("20 levels", "40 columns"),
    in method order; points recorded before reasons were (no ``*_reasons`` key) say so."""
    out = []
    for name, r in sorted(cc["methods"].items()):
        for key in ("levels", "columns"):
            reasons = r.get(f"{key}_reasons") or [""] * len(cc[key])
            for size, t, why in zip(cc[key], r[f"{key}_us"], reasons, strict=True):
                if not math.isfinite(t):
                    out.append((name, f"{size} {key}", why or "reason not recorded"))
    return out


SECTIONS = ("methods", "stack", "world", "run", "cost")


def split_names(text: str) -> list[str]:
    """Comma-separated method names; commas inside ``name[key=value, ...]`` stay."""
    names, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth <= 0:
            names.append(cur.strip())
            cur = ""
        else:
            cur += ch
    return [n for n in [*names, cur.strip()] if n]


def _checked_names(methods: str | None, json_path: str, timed: bool) -> list[str]:
    """The ``--methods`` names (all when not given), each constructed once (when timed), and
    the ``--json`` file checked for writability, before anything is timed (OptionError)."""
    if json_path:
        check_out_file(json_path, "--json")
    names = registry.method_names() if methods is None else split_names(methods)
    if not names:
        raise OptionError("--methods is empty; name at least one (python -m bench list methods)")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise OptionError(f"--methods: {twice[0]!r} is selected twice; name each method once")
    for n in names if timed else ():
        try:
            registry.resolve_method(n).make()
        except registry.UnknownMethodError:
            raise
        except Exception as exc:  # bad parameters, or a constructor that fails
            raise OptionError(f"--methods {n}: {type(exc).__name__}: {exc}") from None
    return names


def _parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="python -m bench perf", description=__doc__.splitlines()[0])
    ap.add_argument("--methods", help="comma-separated names (default: all)")
    ap.add_argument(
        "--repeats", type=option_type("perf.repeats"), default=2000, help="in [1, 1000000]"
    )
    ap.add_argument(
        "--block",
        type=option_type("perf.block"),
        default=20,
        help="consecutive calls of one method per turn (1 = strict round-robin)",
    )
    ap.add_argument(
        "--sections",
        default=",".join(SECTIONS),
        help=f"comma-separated subset of {', '.join(SECTIONS)}",
    )
    ap.add_argument(
        "--stack",
        choices=("paper", "random"),
        default="paper",
        help="time methods on the paper's start-state Stack or a synthetic one",
    )
    ap.add_argument("--json", default="out/perf.json", help="output file ('' for none)")
    return ap


def main(argv: Sequence[str] | None = None, stack: Stack | None = None) -> dict[str, Any]:
    """Command line: print the sections' figures and write them as JSON."""
    ap = _parser()
    args = ap.parse_args(argv)
    sections = [s for s in args.sections.split(",") if s]
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        ap.error(f"unknown section(s) {bad}; valid: {', '.join(SECTIONS)}")
    if not sections:
        ap.error(f"--sections is empty; valid: {', '.join(SECTIONS)}")
    names = _checked_names(args.methods, args.json, bool({"methods", "cost"} & set(sections)))
    out: dict[str, Any] = {}
    if "methods" in sections:
        st = (
            stack
            if stack is not None
            else (paper_stack() if args.stack == "paper" else default_stack())
        )
        rows = time_methods(st, names, args.repeats, block=args.block)
        for r in rows:
            r["target_us"] = target_us(r["name"])
        out["methods"] = rows
        print(
            f"== solve time on the {args.stack} stack ({sum(lv.m for lv in st.levels)} rows, "
            f"{len(st.levels)} levels, {st.n} columns)"
        )
        print(format_table(rows))
    if "stack" in sections:
        out["stack"] = time_stack_build()
        s = out["stack"]
        print(
            f"== stack build along a paper run: median {s['median_us']:.1f} us, p99 "
            f"{s['p99_us']:.1f} us (target <= {s['target_us']:g} us median)"
        )
    if "world" in sections:
        out["world"] = w = time_world()
        print(
            f"== world, 60 s with sensing and disturbances: {w['wall_s']:.2f} s wall, "
            f"real-time factor {w['rtf']:.1f} (CPU {w['rtf_cpu']:.1f}; target >= 30)"
        )
    if "run" in sections:
        out["run"] = r = time_run()
        print(
            f"== {r['scenario']} 60 s with {r['method']}: {r['wall_s']:.2f} s wall "
            f"(target <= {r['target_wall_s']:g} s): world {r['world_s']:.2f} s, stack "
            f"{r['build_s']:.2f} s, solve {r['solve_s']:.2f} s, "
            f"harness {r['harness_s']:.2f} s = {100 * r['harness_overhead']:.0f} % "
            f"(target <= {100 * r['target_overhead']:.0f} %); one control tick (Stack and "
            f"solve) median {r['tick_median_us']:.1f} us, p99 {r['tick_p99_us']:.1f} us "
            f"(target <= {r['target_tick_us']:g} us)"
        )
    if "cost" in sections:
        out["cost"] = cc = cost_curves(names, max(20, args.repeats // 10))
        print("== cost curves: solve time against levels (11 columns) and columns (10 levels)")
        print(format_cost_table(cc))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
