"""Interleaved solve-time measurement of several methods on one Stack.

``python -m bench.perf [--methods a,b] [--repeats N] [--json out.json]`` prints a table and
writes JSON. Methods are timed round-robin in one process (one call of each per round), so
drifts of the host's speed hit all of them alike; ratios to ``simetti`` are the comparable
figures. A short calibration probe (a fixed numpy workload) is timed before and after and
recorded with the results.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bench.contract import Stack
from bench.registry import available_names, make_method
from bench.testing import paper_like_specs, random_stack

REFERENCE = "simetti"


def default_stack() -> Stack:
    """The stack timed by default: ``random_stack(default_rng(0), paper_like_specs())``."""
    return random_stack(np.random.default_rng(0), paper_like_specs())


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
    stack: Stack, names: Sequence[str], repeats: int = 2000, warmup: int = 20
) -> list[dict[str, Any]]:
    """Time ``solve`` of each method on ``stack``, interleaved.

    Args:
        stack: the Stack every method solves.
        names: method names or specs.
        repeats: timed calls per method.
        warmup: untimed calls per method after ``setup``.

    Returns:
        One record per method: name, median_us, p99_us, min_us, ok (of the last solve),
        ratio_to_simetti (median / simetti's median, NaN if simetti is not timed),
        calibration_us (probe before and after, averaged), repeats.
    """
    methods = {}
    for name in names:
        m = make_method(name)
        m.setup(stack)
        for _ in range(warmup):
            m.solve(stack)
        methods[name] = m
    probe_before = calibration_probe()
    times = {name: np.empty(repeats) for name in methods}
    ok = dict.fromkeys(methods, True)
    clock = time.perf_counter_ns
    for k in range(repeats):
        for name, m in methods.items():
            t0 = clock()
            cmd = m.solve(stack)
            times[name][k] = clock() - t0
            ok[name] = cmd.ok
    probe = 0.5 * (probe_before + calibration_probe())
    med = {n: float(np.median(t) / 1e3) for n, t in times.items()}
    ref = med.get(REFERENCE, float("nan"))
    return [
        {
            "name": n,
            "median_us": med[n],
            "p99_us": float(np.percentile(t, 99) / 1e3),
            "min_us": float(t.min() / 1e3),
            "ok": bool(ok[n]),
            "ratio_to_simetti": med[n] / ref,
            "calibration_us": probe,
            "repeats": repeats,
        }
        for n, t in times.items()
    ]


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The records as a fixed-width text table."""
    lines = [f"{'method':<24} {'median us':>10} {'p99 us':>10} {'x simetti':>10} {'ok':>4}"]
    for r in sorted(rows, key=lambda r: r["median_us"]):
        lines.append(
            f"{r['name']:<24} {r['median_us']:>10.1f} {r['p99_us']:>10.1f} "
            f"{r['ratio_to_simetti']:>10.2f} {'yes' if r['ok'] else 'no':>4}"
        )
    if rows:
        lines.append(f"calibration probe: {rows[0]['calibration_us']:.2f} us")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None, stack: Stack | None = None) -> list[dict[str, Any]]:
    """Command line: time methods on ``stack`` (default :func:`default_stack`)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default="", help="comma-separated names (default: all)")
    ap.add_argument("--repeats", type=int, default=2000)
    ap.add_argument("--json", default="out/perf.json", help="output file ('' for none)")
    args = ap.parse_args(argv)
    names = [n for n in args.methods.split(",") if n] or available_names()
    rows = time_methods(stack if stack is not None else default_stack(), names, args.repeats)
    print(format_table(rows))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
