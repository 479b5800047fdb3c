"""The generated Markdown report of a results folder (never edited by hand).

``python -m bench report DIR`` rebuilds ``DIR/report.md`` and ``DIR/figures/*.png`` from the
saved table and traces, without rerunning anything.

Summary scores follow qpbenchmark: for each metric, the shifted geometric mean over all
(scenario, seed) runs of a method, ``exp(mean(log(x + s))) - s``, divided by the best
method's value (so the best is 1.0). A failed or timed-out run counts as a penalty value:
ten times the worst value any method reached on that metric in that scenario (or 10 s of
the metric's shift when nothing succeeded). Smaller is better for every scored metric.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bench import plots, registry
from bench.findings import findings_section
from bench.limitations import KNOWN_LIMITATIONS
from bench.metrics import METRIC_DEFINITIONS, continuity_exponent
from bench.results import ResultsDir, load_meta

SCORED: tuple[tuple[str, str, float], ...] = (
    ("solve_median_us", "CPU time (median solve) [us]", 10.0),
    ("viol_norm_max", "worst violation / band [1]", 0.01),
    ("max_jump_qdot", "max jump of qdot [rad/s]", 1e-3),
    ("final_pos_err", "final end-effector error [m]", 0.01),
)
"""(metric, label, shift) of the summary scores."""


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    try:
        f = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(f):
        return "-"
    if f == 0:
        return "0"
    if abs(f) >= 1000 or abs(f) < 1e-3:
        return f"{f:.2e}"
    return f"{f:.{digits}g}"


def md_table(df: pd.DataFrame) -> str:
    """A DataFrame as a GitHub Markdown table (values formatted)."""
    if df.empty:
        return "_(no rows)_\n"
    head = "| " + " | ".join(str(c) for c in df.columns) + " |"
    sep = "|" + "|".join("---" for _ in df.columns) + "|"
    lines = [head, sep]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_fmt(v) for v in r.to_numpy()) + " |")
    return "\n".join(lines) + "\n"


def shifted_geomean(x: np.ndarray, shift: float) -> float:
    """exp(mean(log(x + shift))) - shift, for x >= 0."""
    x = np.asarray(x, dtype=float)
    if len(x) == 0:
        return float("nan")
    return float(np.exp(np.mean(np.log(np.maximum(x, 0.0) + shift))) - shift)


def summary_scores(table: pd.DataFrame) -> pd.DataFrame:
    """Per method: normalized shifted geometric means of the scored metrics (best = 1)."""
    if table.empty:
        return pd.DataFrame()
    rows: dict[str, dict[str, float]] = {m: {} for m in sorted(table["method"].unique())}
    for metric, label, shift in SCORED:
        if metric not in table:
            continue
        vals: dict[str, list[float]] = {m: [] for m in rows}
        for _, g in table.groupby("scenario"):
            ok = g[g["status"] == "ok"][metric].astype(float)
            ok = ok[np.isfinite(ok)]
            penalty = 10.0 * float(ok.max()) if len(ok) and ok.max() > 0 else 10.0 * shift
            for _, r in g.iterrows():
                x = float(r[metric]) if r["status"] == "ok" and pd.notna(r[metric]) else penalty
                vals[r["method"]].append(x if math.isfinite(x) else penalty)
        sgm = {m: shifted_geomean(np.array(v), shift) for m, v in vals.items() if v}
        finite = [v for v in sgm.values() if math.isfinite(v)]
        best = min(finite) if finite else float("nan")
        for m, v in sgm.items():
            rows[m][label] = (v + shift) / (best + shift) if math.isfinite(best) else float("nan")
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "method"
    out = out.reset_index()
    n_runs = table.groupby("method").size()
    n_ok = table[table["status"] == "ok"].groupby("method").size()
    out.insert(1, "runs", [int(n_runs.get(m, 0)) for m in out["method"]])
    out.insert(2, "ok", [int(n_ok.get(m, 0)) for m in out["method"]])
    succ = table.groupby("method")["success"].mean() if "success" in table else None
    if succ is not None:
        out.insert(3, "success rate", [float(succ.get(m, 0.0)) for m in out["method"]])
    return out


PER_SCENARIO = (
    ("success", "success", "mean"),
    ("final_pos_err", "final pos err [m]", "median"),
    ("time_to_reach", "time to reach [s]", "median"),
    ("viol_norm_max", "max viol/band", "max"),
    ("joint_stop_penetration", "stop pen. [rad]", "max"),
    ("max_jump_qdot", "max jump qdot [rad/s]", "max"),
    ("max_jump_v", "max jump v [m/s]", "max"),
    ("jerk_rms_qdot", "jerk RMS [rad/s^3]", "median"),
    ("vehicle_path", "vehicle path [m]", "median"),
    ("visible_fraction", "visible", "median"),
    ("fidelity_gap_max", "fidelity gap", "max"),
    ("solve_median_us", "solve median [us]", "median"),
    ("solve_p99_us", "solve p99 [us]", "median"),
)


def scenario_table(g: pd.DataFrame) -> pd.DataFrame:
    """One row per method in a scenario, aggregated over seeds."""
    rows = []
    for m, gm in g.groupby("method"):
        ok = gm[gm["status"] == "ok"]
        r: dict[str, Any] = {"method": m, "runs": len(gm), "ok": len(ok)}
        for col, label, how in PER_SCENARIO:
            src = gm if col == "success" else ok
            if col not in src or src[col].dropna().empty:
                r[label] = None
                continue
            x = src[col].astype(float)
            r[label] = getattr(x, how)()
        fails = gm[gm["status"] != "ok"]
        r["failures"] = (
            "; ".join(
                sorted(
                    {
                        f"{s}: {str(rs)[:60]}"
                        for s, rs in zip(fails["status"], fails["reason"], strict=False)
                    }
                )
            )
            or "-"
        )
        rows.append(r)
    return pd.DataFrame(rows)


def _names(ms: list[str]) -> str:
    return ", ".join(f"`{m}`" for m in ms) if ms else "none"


def reading(g: pd.DataFrame) -> str:
    """A short reading of one scenario's runs, generated from the numbers (no judgement
    beyond what they show)."""
    ok = g[g["status"] == "ok"]
    lines = []
    fails = sorted(set(g.loc[g["status"] != "ok", "method"]))
    if fails:
        lines.append(f"Runs that did not finish: {_names(fails)} (reasons in the table).")
    if "success" in g:
        by = g.groupby("method")["success"].mean()
        reached = [m for m, v in by.items() if v >= 1.0]
        never = [m for m, v in by.items() if v <= 0.0 and m not in fails]
        lines.append(
            f"Reached the grasp pose in every seed: {_names(reached)}; never: {_names(never)}."
        )
    if "viol_norm_max" in ok and not ok.empty:
        worst = ok.groupby("method")["viol_norm_max"].max().sort_values()
        clean = [m for m, v in worst.items() if v <= 1e-9]
        lines.append(
            f"Kept every inequality within its hard bound: {_names(clean)}. Largest "
            f"excursion: `{worst.index[-1]}` at {_fmt(worst.iloc[-1])} bands"
            + (
                f" (on {_worst_objective(ok, str(worst.index[-1]))})."
                if worst.iloc[-1] > 0
                else "."
            )
        )
    if "max_jump_qdot" in ok and not ok.empty:
        j = ok.groupby("method")["max_jump_qdot"].max().sort_values()
        lines.append(
            f"Smoothest joint-rate command: `{j.index[0]}` (max step {_fmt(j.iloc[0])} "
            f"rad/s); roughest: `{j.index[-1]}` ({_fmt(j.iloc[-1])} rad/s)."
        )
    if "solve_median_us" in ok and not ok.empty:
        t = ok.groupby("method")["solve_median_us"].median().sort_values()
        lines.append(
            f"Fastest solve: `{t.index[0]}` ({_fmt(t.iloc[0])} us median), slowest: "
            f"`{t.index[-1]}` ({_fmt(t.iloc[-1])} us, {t.iloc[-1] / t.iloc[0]:.1f}x)."
        )
    return "Reading: " + " ".join(lines) + "\n"


def _worst_objective(ok: pd.DataFrame, method: str) -> str:
    g = ok[ok["method"] == method]
    cols = [c for c in g.columns if c.startswith("viol_norm/")]
    if not cols:
        return "?"
    worst = g[cols].max().astype(float)
    return str(worst.idxmax())[len("viol_norm/") :]


def continuity_points(table: pd.DataFrame) -> pd.DataFrame:
    """(method, dt, max_jump_qdot) of the continuity suite's successful runs."""
    if table.empty or "control_rate" not in table:
        return pd.DataFrame(columns=["method", "dt", "max_jump_qdot"])
    c = table[table["scenario"].str.startswith("continuity_") & (table["status"] == "ok")]
    if c.empty:
        return pd.DataFrame(columns=["method", "dt", "max_jump_qdot"])
    pts = c.groupby(["method", "control_rate"])["max_jump_qdot"].max().reset_index()
    pts["dt"] = 1.0 / pts["control_rate"]
    return pts[["method", "dt", "max_jump_qdot"]]


def continuity_table(table: pd.DataFrame) -> pd.DataFrame:
    pts = continuity_points(table)
    rows = []
    for m, g in pts.groupby("method"):
        rows.append(
            {
                "method": m,
                "rates": len(g),
                "continuity exponent": continuity_exponent(
                    g["dt"].to_numpy(), g["max_jump_qdot"].to_numpy()
                ),
            }
        )
    return pd.DataFrame(rows)


def _methods_table(methods: list[str]) -> pd.DataFrame:
    info = {i.name: i for i in registry.list_methods()}
    rows = []
    for m in methods:
        i = info.get(m)
        rows.append(
            {
                "method": m,
                "family": i.family if i else "(plugin)",
                "description": i.description if i else "",
            }
        )
    return pd.DataFrame(rows)


def _fig_name(scenario: str, method: str, which: str) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in method)
    return f"{which}__{scenario}__{safe}.png"


def make_figures(root: Path, table: pd.DataFrame, figures: str = "paper") -> dict[str, Any]:
    """Write every figure; returns {key: relative path} for embedding."""
    rdir = ResultsDir(root)
    figdir = root / "figures"
    out: dict[str, Any] = {"paper": {}, "compare": {}}
    if table.empty:
        return out
    figure_methods = set(registry.method_names("paper_figures", available=False))
    seed0 = table[(table["seed"] == table["seed"].min())]
    by_scen: dict[str, dict[str, pd.DataFrame]] = {}
    for _, r in seed0.iterrows():
        tr = rdir.load_trace(str(r["run_id"])) if "run_id" in r else None
        if tr is None or tr.empty:
            continue
        by_scen.setdefault(r["scenario"], {})[r["method"]] = tr
    # scenarios whose traces are not in the folder (the committed reference results keep
    # only tables and figures): embed the figures drawn when the traces were there
    for scen in sorted(set(table["scenario"]) - set(by_scen)):
        if str(scen).startswith("continuity_"):
            continue
        for m in sorted(set(table.loc[table["scenario"] == scen, "method"])):
            ps = [figdir / _fig_name(scen, m, w) for w in ("fig6", "fig7", "fig8")]
            if all(p.exists() for p in ps):
                out["paper"][(scen, m)] = [str(p.relative_to(root)) for p in ps]
        kept = [figdir / f"{w}__{scen}.png" for w in ("cpu", "ee_error", "central_vs_dp")]
        out["compare"][scen] = [str(p.relative_to(root)) for p in kept if p.exists()]
    for scen, traces in by_scen.items():
        if str(scen).startswith("continuity_"):
            continue  # the rate sweep has its own figure
        for m, tr in traces.items():
            if figures != "all" and m not in figure_methods:
                continue
            title = f"{scen}, {m}"
            mu = next((c[4:] for c in tr.columns if c.startswith("obj/manip")), "manipulability")
            p6 = plots.fig6_activations(tr, title, figdir / _fig_name(scen, m, "fig6"))
            p7 = plots.fig7_manipulability_joints(
                tr, title, figdir / _fig_name(scen, m, "fig7"), mu, *_joint_limits(tr)
            )
            p8 = plots.fig8_velocities(tr, title, figdir / _fig_name(scen, m, "fig8"))
            out["paper"][(scen, m)] = [str(p.relative_to(root)) for p in (p6, p7, p8)]
        p = plots.cpu_time_distributions(
            traces, f"solve time per tick, {scen}", figdir / f"cpu__{scen}.png"
        )
        q = plots.ee_error_over_time(
            traces, f"end-effector error, {scen}", figdir / f"ee_error__{scen}.png"
        )
        out["compare"][scen] = [str(p.relative_to(root)), str(q.relative_to(root))]
        dp = _central_and_dp(traces, seed0[seed0["scenario"] == scen], figure_methods)
        if len(dp) == 2 and max(float(tr["current"].max()) for tr in dp.values()) > 0:
            c = plots.centralized_vs_dp(
                dp,
                f"centralized vs DP under current, {scen}",
                figdir / f"central_vs_dp__{scen}.png",
            )
            out["compare"][scen].append(str(c.relative_to(root)))
    v = plots.violation_vs_jump(table, figdir / "violation_vs_jump.png")
    out["violation_vs_jump"] = str(v.relative_to(root))
    pts = continuity_points(table)
    if not pts.empty:
        c = plots.continuity_sweep(pts, figdir / "continuity.png")
        out["continuity"] = str(c.relative_to(root))
    return out


def _joint_limits(trace: pd.DataFrame) -> tuple[list[float], list[float]]:
    """The physical joint stops recorded in a trace (``stop_lower/qi``, ``stop_upper/qi``)."""
    n = sum(1 for c in trace.columns if c.startswith("stop_lower/"))
    lower = [float(trace[f"stop_lower/q{i}"].iloc[0]) for i in range(1, n + 1)]
    upper = [float(trace[f"stop_upper/q{i}"].iloc[0]) for i in range(1, n + 1)]
    return lower, upper


def _central_and_dp(
    traces: Mapping[str, pd.DataFrame], rows: pd.DataFrame, figure_methods: set[str]
) -> dict[str, pd.DataFrame]:
    """One centralized and one DP method among the paper-figure methods, with traces that
    carry the sea current (the centralized-vs-DP figure under current)."""
    central: set[bool] = set()
    out: dict[str, pd.DataFrame] = {}
    for _, r in rows.sort_values("method").iterrows():
        m = str(r["method"])
        kind = bool(r.get("centralized", True))
        if m in figure_methods and m in traces and kind not in central:
            if "current" in traces[m]:
                central.add(kind)
                out[m] = traces[m]
    return out


def _meta_section(meta: Mapping[str, Any]) -> str:
    mach = meta.get("machine", {})
    pk = mach.get("packages", {})
    lines = [
        f"- commit: `{(mach.get('commit') or 'unknown')[:12]}`"
        + (" (dirty tree)" if mach.get("dirty") else ""),
        f"- machine: {mach.get('platform', '?')}, CPU {mach.get('cpu', '?')}, "
        f"{mach.get('cpu_count', '?')} cores, Python {mach.get('python', '?')}",
        f"- executor: {meta.get('executor', '?')}; BLAS/OpenMP threads per worker: "
        f"{(mach.get('threads') or {}).get('OMP_NUM_THREADS', '?')}",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in pk.items() if v),
        f"- sweep wall time: {_fmt(meta.get('sweep_wall_s'))} s",
    ]
    return "\n".join(lines) + "\n"


def _continuity_section(table: pd.DataFrame, figs: Mapping[str, Any]) -> str:
    """The continuity-exponent table and its reading (empty without the rate sweep)."""
    ct = continuity_table(table)
    if ct.empty:
        return ""
    parts: list[str] = []
    parts.append("## Continuity exponent\n")
    parts.append(
        "Slope of log(max jump of qdot) against log(dt) over the continuity suite's rate "
        "sweep: about 1 for a law continuous in time, about 0 for one that jumps.\n"
    )
    parts.append(md_table(ct))
    good = [m for m, e in zip(ct["method"], ct["continuity exponent"], strict=True) if e >= 0.8]
    bad = [m for m, e in zip(ct["method"], ct["continuity exponent"], strict=True) if e < 0.8]
    parts.append(
        f"Reading: exponent at least 0.8 (jumps shrink with the control period, a "
        f"continuous law): {_names(good)}; below 0.8 (jumps that do not shrink): "
        f"{_names(bad)}.\n"
    )
    if "continuity" in figs:
        parts.append(f"\n![continuity]({figs['continuity']})\n")
    return "\n".join(parts)


def _anatomy_row(r: pd.Series) -> dict[str, Any] | None:
    try:
        entries = json.loads(str(r.get("jump_anatomy", "")))
    except (TypeError, ValueError):
        return None
    if not entries:
        return None
    e = entries[0]
    moved = []
    before, after = e.get("residual_before", {}), e.get("residual_after", {})
    for lv, b in before.items():
        a = after.get(lv, math.nan)
        if math.isfinite(a) and abs(a - b) > 1e-6 * max(1.0, abs(b)):
            moved.append(f"{lv} {b:.3g}->{a:.3g}")
    return {
        "scenario": r["scenario"],
        "method": r["method"],
        "step [rad/s]": _fmt(e["step_qdot"]),
        "t [s]": _fmt(e["time"]),
        "joint": e["joint"],
        "vehicle tick": "yes" if e["vehicle_tick"] else "no",
        "band changes": "; ".join(e.get("status_changes", [])) or "none",
        "diagnostics": "; ".join(e.get("diagnostics_changed", [])) or "-",
        "fallback": "; ".join(e.get("fallback", [])) or "no",
        "level residuals moved": "; ".join(moved) or "none",
        "Lipschitz growth": _fmt(e.get("lipschitz_growth")),
    }


def anatomy_section(table: pd.DataFrame) -> str:
    """The largest command step of every (scenario, method), seed 0, explained."""
    if "jump_anatomy" not in table:
        return ""
    ok = table[(table["status"] == "ok") & (table["seed"] == table["seed"].min())]
    rows = [x for _, r in ok.iterrows() if (x := _anatomy_row(r)) is not None]
    if not rows:
        return ""
    text = (
        "## Jump anatomy\n\n"
        "The largest step of the commanded joint rates in each run (seed 0): when, which "
        "joint, whether the vehicle command was updated at that tick, which objectives "
        "crossed an activation-band boundary (inactive / band / past the bound), the method's "
        "diagnostics that changed most, any fallback or retry, the level residuals that moved, "
        "and the growth exponent of the open-loop Lipschitz ratio (about 0: the law is "
        "continuous in its data and the step comes from the data's own change; about 1: the "
        "solver itself jumps). The first command from rest is reported separately as "
        "`initial_step_qdot`.\n"
    )
    return text + md_table(pd.DataFrame(rows))


def cost_section(root: Path) -> str:
    """Cost growth from ``perf.json`` in the folder (``bench perf --sections cost``), if any."""
    path = root / "perf.json"
    try:
        cc = json.loads(path.read_text()).get("cost")
    except (OSError, ValueError, AttributeError):
        return ""
    if not cc:
        return ""
    rows = []
    for name, r in sorted(cc["methods"].items()):
        row = {"method": name}
        row.update(
            {f"{L} levels [us]": _fmt(t) for L, t in zip(cc["levels"], r["levels_us"], strict=True)}
        )
        row["levels exponent"] = _fmt(r["levels_exponent"])
        row.update(
            {f"{n} cols [us]": _fmt(t) for n, t in zip(cc["columns"], r["columns_us"], strict=True)}
        )
        row["columns exponent"] = _fmt(r["columns_exponent"])
        rows.append(row)
    fig = plots.cost_curves(cc, root / "figures" / "cost_curves.png")
    return (
        "## Cost growth\n\n"
        "Median solve time on synthetic stacks with the paper's structure (joint limits on "
        "top, scalar inequalities, end-effector position and attitude, vehicle motion last), "
        "growing the number of levels at 11 columns and the number of columns at 10 levels; "
        "the exponent is the slope of log time against log size (from `perf.json`, written "
        "by `python -m bench perf --sections cost --json <folder>/perf.json`). A dash marks a "
        "size where the method's solve failed, with its reason below the table; the figure "
        "leaves the `.numpy` references out.\n\n"
        + md_table(pd.DataFrame(rows))
        + _cost_failures_text(cc)
        + f"\n![cost curves]({fig.relative_to(root)})\n"
    )


def _cost_failures_text(cc: dict[str, Any]) -> str:
    """The failed cost points as a list (method, size, the solve's reason), or ""."""
    from bench.perf_cost import cost_failures

    failed = cost_failures(cc)
    if not failed:
        return ""
    items = "".join(f"- `{name}` at {size}: {why}\n" for name, size, why in failed)
    return "\nFailed points:\n\n" + items


def _plugin_sections(root: Path, table: pd.DataFrame) -> list[str]:
    """The registered sections; one that fails on this table (older columns) is a note."""
    out = []
    for name, section in registry.report_sections().items():
        try:
            out.append(section(root, table))
        except (KeyError, ValueError, TypeError, IndexError, ArithmeticError) as exc:
            why = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            print(f"warning: report section {name!r} left out: {why}", file=sys.stderr)
            out.append(f"_Section {name!r} left out: this folder's table lacks it ({why})._\n")
    return out


def write_report(root: str | Path, figures: str = "paper") -> Path:
    """(Re)generate ``report.md`` and the figures of a results folder."""
    root = Path(root)
    rdir = ResultsDir(root)
    table = rdir.write_table()
    meta = load_meta(root)  # {} when missing or unreadable (the CLI names it)
    figs = make_figures(root, table, figures)
    parts = ["# ineqbench report\n", "_Generated by `python -m bench report`; do not edit._\n"]
    first = findings_section(table, root, figs)
    if first:
        parts.append(first)
    parts.append("## Metadata\n")
    parts.append(_meta_section(meta))
    if table.empty:
        parts.append("\nNo runs in this folder.\n")
        (root / "report.md").write_text("\n".join(parts))
        return root / "report.md"
    suites = ", ".join(sorted(table["suite"].unique()))
    parts.append(
        f"- suites: {suites}; runs: {len(table)}; ok: {int((table['status'] == 'ok').sum())}\n"
    )
    parts.append("## Methods\n")
    parts.append(md_table(_methods_table(sorted(table["method"].unique()))))
    parts.extend(_plugin_sections(root, table))
    parts.append("## Summary scores\n")
    parts.append(
        "Shifted geometric mean over all runs of each method, normalized so the best method is "
        "1.0 (smaller is better). A failed run counts as ten times the worst value reached in "
        "its scenario. Shifts: " + ", ".join(f"{label}: {s:g}" for _, label, s in SCORED) + ".\n"
    )
    parts.append(md_table(summary_scores(table)))
    continuity = _continuity_section(table, figs)
    if continuity:
        parts.append(continuity)
    parts.append("## Results by scenario\n")
    known = registry.scenarios()
    order = {name: i for i, name in enumerate(known)}
    scen_order = sorted(table["scenario"].unique(), key=lambda n: (order.get(n, 10**6), n))
    for scen in scen_order:
        g = table[table["scenario"] == scen]
        parts.append(f"### {scen}\n")
        if scen in known:
            parts.append(f"{known[str(scen)].description}.\n")
        else:
            parts.append("(a scenario no plug-in registers in this installation)\n")
        parts.append(md_table(scenario_table(g)))
        parts.append(reading(g))
        for p in figs["compare"].get(scen, []):
            parts.append(f"\n![{Path(p).stem}]({p})\n")
    anat = anatomy_section(table)
    if anat:
        parts.append(anat)
    cost = cost_section(root)
    if cost:
        parts.append(cost)
    parts.append("## Constraint violation against continuity\n")
    parts.append(f"![violation vs jump]({figs['violation_vs_jump']})\n")
    if figs["paper"]:
        figure_methods = set(registry.method_names("paper_figures", available=False))
        parts.append("## The paper's figures 6-8 for each (scenario, method)\n")
        for (scen, m), ps in sorted(figs["paper"].items()):
            if m in figure_methods and "figures" in getattr(known.get(scen), "tags", ()):
                parts.append(f"### {scen}, {m}\n")
                for p in ps:
                    parts.append(f"![{Path(p).stem}]({p})\n")
        others = [(k, ps) for k, ps in sorted(figs["paper"].items())]
        parts.append(
            "\nAll figures: " + ", ".join(f"[{s}/{m}]({ps[0]})" for (s, m), ps in others) + "\n"
        )
    parts.append("## Metric definitions\n")
    parts.append(
        md_table(pd.DataFrame(METRIC_DEFINITIONS, columns=["metric", "unit", "definition"]))
    )
    parts.append("## Known limitations\n")
    parts.append("\n".join(f"- {x}" for x in KNOWN_LIMITATIONS) + "\n")
    path = root / "report.md"
    path.write_text("\n".join(parts))
    return path
