"""The README's speed table, generated from a ``perf.json`` (``python -m bench perf --json``).

``python -m bench.speed_table results/perf.json`` prints the Markdown block that the README
carries between ``<!-- speed-table -->`` markers (a test checks that the two agree, so the
README's figures are always those of the committed ``results/perf.json``). Keys read:

- ``methods``: list of ``{name, median_us, p99_us, ratio_to_reference, calibration_us,
  target_us, ok}`` (section ``methods``);
- ``stack``: ``{median_us, p99_us, target_us}``; ``world``: ``{wall_s, rtf}``;
- ``run``: ``{scenario, method, wall_s, world_s, build_s, solve_s, harness_overhead,
  tick_median_us, tick_p99_us, target_wall_s, target_overhead, target_tick_us}``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

MARK = "<!-- speed-table -->"


REQUIRED: dict[str, tuple[str, ...]] = {
    "methods": ("name", "median_us", "p99_us", "ratio_to_reference"),
    "stack": ("median_us", "p99_us"),
    "world": ("wall_s", "rtf"),
    "run": ("scenario", "method", "wall_s", "world_s", "build_s", "solve_s", "harness_overhead"),
}
"""Keys each section must hold (the others are optional); ``methods`` is a list of them."""

TEXT_KEYS = ("name", "scenario", "method")
"""The required keys that hold text; the others hold numbers."""


class PerfFileError(ValueError):
    """A perf.json that is not the output of ``python -m bench perf --json``."""


def check_perf(perf: Any) -> dict[str, Any]:
    """``perf`` when it has the schema above, else PerfFileError naming the first fault."""
    if not isinstance(perf, dict):
        raise PerfFileError(f"holds {type(perf).__name__}, not an object with {list(REQUIRED)}")
    if not any(perf.get(k) for k in REQUIRED):
        raise PerfFileError(f"has none of the sections {list(REQUIRED)}")
    for sec, keys in REQUIRED.items():
        val = perf.get(sec)
        if not val:
            continue
        rows = val if sec == "methods" else [val]
        if not isinstance(rows, list):
            raise PerfFileError(f"{sec} is {type(val).__name__}, expected a list of objects")
        for i, r in enumerate(rows):
            where = f"{sec}[{i}]" if sec == "methods" else sec
            if not isinstance(r, dict):
                raise PerfFileError(f"{where} is {type(r).__name__}, expected an object")
            missing = [k for k in keys if k not in r]
            if missing:
                raise PerfFileError(f"{where} lacks {missing}; expected keys {list(keys)}")
            bad = [k for k in keys if k not in TEXT_KEYS and not isinstance(r[k], int | float)]
            if bad:
                raise PerfFileError(f"{where}: {bad} must be numbers, got {[r[k] for k in bad]}")
    return perf


def _f(x: Any, digits: int = 1) -> str:
    return "-" if x is None else f"{float(x):.{digits}f}"


def speed_markdown(perf: dict[str, Any]) -> str:
    """The speed block (methods table and closed-loop figures) of one perf.json."""
    rows = sorted(perf.get("methods") or [], key=lambda r: r["median_us"])
    out: list[str] = []
    if rows:
        probe = rows[0].get("calibration_us")
        ref_row = min(rows, key=lambda r: abs(r.get("ratio_to_reference", 0.0) - 1.0))
        hq = next((r for r in rows if r["name"] == "hqp_daqp"), None)
        out.append(
            f"Solve time on the paper Stack (calibration probe {_f(probe, 2)} us on this host; "
            f"ratios to `{ref_row['name']}` in the same process"
            + (f"; `hqp_daqp` / `{ref_row['name']}` = {hq['ratio_to_reference']:.2f}" if hq else "")
            + "):\n"
        )
        out.append("| method | median [us] | p99 [us] | ratio | target [us] | met |")
        out.append("|---|---|---|---|---|---|")
        for r in rows:
            tgt = r.get("target_us")
            met = "-" if tgt is None else ("yes" if r["median_us"] <= tgt else "no")
            out.append(
                f"| `{r['name']}` | {_f(r['median_us'])} | {_f(r['p99_us'])} | "
                f"{r['ratio_to_reference']:.2f} | {_f(tgt, 0)} | {met} |"
            )
        out.append("")
    lines = []
    if st := perf.get("stack"):
        lines.append(
            f"- Stack build along a run: median {_f(st['median_us'])} us, p99 "
            f"{_f(st['p99_us'])} us (target <= {_f(st.get('target_us'), 0)} us)."
        )
    if w := perf.get("world"):
        lines.append(
            f"- World, 60 s with sensing and disturbances: {_f(w['wall_s'], 2)} s wall, "
            f"real-time factor {_f(w['rtf'])}."
        )
    if r := perf.get("run"):
        lines.append(
            f"- A 60 s `{r['scenario']}` run with `{r['method']}`: {_f(r['wall_s'], 2)} s wall "
            f"(target <= {_f(r.get('target_wall_s'))} s; world {_f(r['world_s'], 2)} s, Stack "
            f"{_f(r['build_s'], 2)} s, solve {_f(r['solve_s'], 2)} s, harness "
            f"{100 * r['harness_overhead']:.0f} % of those, target <= "
            f"{100 * r.get('target_overhead', 0.0):.0f} %); one control tick (Stack and solve) "
            f"median {_f(r.get('tick_median_us'))} us, p99 {_f(r.get('tick_p99_us'))} us "
            f"(target <= {_f(r.get('target_tick_us'), 0)} us)."
        )
    out.extend(lines)
    return "\n".join(out).strip() + "\n"


def readme_block(text: str) -> str | None:
    """The text between the two speed-table markers of a README, or None."""
    parts = text.split(MARK)
    return parts[1].strip() + "\n" if len(parts) == 3 else None


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0] if args else "results/perf.json")
    if len(args) > 1:
        print("error: bench.speed_table takes one perf.json file", file=sys.stderr)
        return 2
    try:
        perf = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        print(f"error: bench.speed_table: cannot read {path}: {exc}", file=sys.stderr)
        return 2
    try:
        text = speed_markdown(check_perf(perf))
    except PerfFileError as exc:
        print(f"error: bench.speed_table: {path} {exc} (write it with `python -m bench perf "
              "--json FILE`)", file=sys.stderr)  # fmt: skip
        return 2
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
