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
- ``cost`` (:mod:`bench.perf_cost`): median solve time of every method on synthetic stacks
  with the paper's structure (:func:`~bench.perf_cost.scaled_specs`), growing the number of
  levels (5, 10, 20, 40 at 11 columns) and of columns (11, 20, 40 at 10 levels), with the
  fitted growth exponent (slope of log time against log size) per method; each point's
  repeats are cut to a 0.5 s budget (:data:`~bench.perf_cost.COST_BUDGET_S`, at least 5)
  and recorded, and a failed point's reason too.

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
from bench.contract import Stack
from bench.options import OneLineParser, OptionError, check_out_file, option_type
from bench.perf_cost import _raised, calibration_probe, cost_curves, format_cost_table
from bench.scenario import Episode
from bench.testing import paper_like_specs, random_stack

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
    return rows + [_failed_row(n, why, probe) for n, why in failed.items()]


def _failed_row(name: str, why: str, probe: float) -> dict[str, Any]:
    """:func:`time_methods`' record of a method that raised: NaN times and its reason."""
    nan = float("nan")
    times = {"median_us": nan, "p99_us": nan, "min_us": nan, "ratio_to_reference": nan}
    return {
        "name": name,
        **times,
        "ok": False,
        "reason": why,
        "calibration_us": probe,
        "repeats": 0,
    }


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
        names = {r["name"] for r in rows}
        if ref not in names:
            lines.append(f"(no ratios: the reference method {ref} is not in this run)")
        if previous:
            both = [f"{n} {previous[n]:.1f}" for n in sorted(previous) if n in names]
            lines.append(
                "previous committed medians [us]: "
                + (", ".join(both) or "none of these methods is in the committed perf.json")
            )
    return "\n".join(lines)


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
