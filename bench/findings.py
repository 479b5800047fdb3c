"""The report's first page: what the runs in a results folder found, in five sentences.

Every sentence is generated from the results table (no hand-written number), so it stays
true when the results are regenerated:

1. continuity in time: the ratio of each method's largest joint-rate step at the slowest and
   the fastest control rate of the continuity suite (a law continuous in time has steps
   proportional to the period: ratio about the rate ratio; a jumping law: about 1);
2. the mechanism of the largest step of each method that is not continuous, from the jump
   anatomy (:mod:`bench.anatomy`) of its fastest-rate run: which joint, when, which
   objectives crossed a band, and whether the solver itself jumps (Lipschitz growth near 1);
3. the goal: in how many of the paper suite's scenarios each method reached and held the
   grasp pose;
4. the constraints: who kept every inequality within its hard bound, and the largest
   excursion;
5. the cost: median solve time relative to the reference method, on the perf figures of the
   same folder when present (one process, one Stack, same run) or else the runs' own
   timings on ``paper_sim``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

CONTINUOUS_RATIO = 3.0
"""A method counts as continuous in time when its largest step at the fastest rate is at
least this many times smaller than at the slowest (the suite's rates span 8x, 50 to 400 Hz;
the issue's test uses 3 for 4x between 100 and 400 Hz)."""

REFERENCE_METHOD = "simetti"
"""The method the cost sentence divides by (the seed's law)."""


def _names(ms: list[str]) -> str:
    return ", ".join(f"`{m}`" for m in ms) if ms else "none"


def _g(x: float) -> str:
    return f"{x:.2g}" if abs(x) < 10 else f"{x:.0f}"


def step_ratios(table: pd.DataFrame) -> pd.DataFrame:
    """Per method: largest qdot step at the slowest and fastest continuity rate, and ratio."""
    cols = ["method", "slow_rate", "fast_rate", "slow_step", "fast_step", "ratio"]
    if table.empty or not {"control_rate", "max_jump_qdot", "status"} <= set(table.columns):
        return pd.DataFrame(columns=cols)
    c = table[table["scenario"].astype(str).str.startswith("continuity_")]
    c = c[c["status"] == "ok"]
    rows = []
    for m, g in c.groupby("method"):
        by = g.groupby("control_rate")["max_jump_qdot"].max()
        if len(by) < 2:
            continue
        lo, hi = float(by.index.min()), float(by.index.max())
        s_lo, s_hi = float(by.loc[lo]), float(by.loc[hi])
        ratio = s_lo / s_hi if s_hi > 0 else math.inf
        rows.append(dict(zip(cols, [m, lo, hi, s_lo, s_hi, ratio], strict=True)))
    return pd.DataFrame(rows, columns=cols)


def _mechanism(table: pd.DataFrame, method: str, rate: float) -> str:
    """One clause: the anatomy of the method's largest step at ``rate`` (seed 0)."""
    g = table[
        (table["method"] == method)
        & (table["control_rate"] == rate)
        & table["scenario"].astype(str).str.startswith("continuity_")
    ]
    if g.empty or "jump_anatomy" not in g:
        return f"`{method}`: no anatomy recorded"
    try:
        entries = json.loads(str(g.iloc[0]["jump_anatomy"]))
    except (TypeError, ValueError):
        entries = []
    e: dict[str, Any] = entries[0] if isinstance(entries, list) and entries else {}
    nums = (e.get("step_qdot"), e.get("time")) if isinstance(e, dict) else (None,)
    if not all(isinstance(x, int | float) for x in nums) or "joint" not in e:
        return f"`{method}`: no anatomy recorded"
    bands = e.get("status_changes") or []
    growth = e.get("lipschitz_growth")
    growth = growth if isinstance(growth, int | float) else None
    what = (
        "the solver's answer itself jumps (Lipschitz growth "
        if growth is not None and math.isfinite(growth) and growth > 0.5
        else "the data moved (Lipschitz growth "
    )
    what += f"{_g(growth)})" if growth is not None and math.isfinite(growth) else "n/a)"
    band = f"band changes: {'; '.join(bands[:2])}" if bands else "no band crossed"
    return (
        f"`{method}` {_g(float(e['step_qdot']))} rad/s on {e['joint']} at "
        f"t = {float(e['time']):.2f} s, {band}, {what}"
    )


def _continuity_sentences(table: pd.DataFrame) -> list[str]:
    sr = step_ratios(table)
    if sr.empty:
        return []
    lo, hi = int(sr["slow_rate"].min()), int(sr["fast_rate"].max())
    good = sr[sr["ratio"] >= CONTINUOUS_RATIO].sort_values("fast_step")
    bad = sr[sr["ratio"] < CONTINUOUS_RATIO].sort_values("fast_step", ascending=False)
    first = (
        f"**Continuity in time.** From {lo} to {hi} Hz control, the largest joint-rate step "
        f"shrinks at least {CONTINUOUS_RATIO:g}x for {_names(list(good['method']))}; it does "
        f"not for {_names(list(bad['method']))}"
    )
    if not bad.empty:
        first += " (" + ", ".join(
            f"`{r.method}` {_g(r.slow_step)} -> {_g(r.fast_step)} rad/s" for r in bad.itertuples()
        )
        first += ")"
    out = [first + "."]
    if not bad.empty:
        out.append(
            "**Mechanism of the steps that do not shrink** (largest step at "
            f"{hi} Hz, jump anatomy): "
            + "; ".join(_mechanism(table, str(m), float(hi)) for m in bad["method"])
            + "."
        )
    return out


def _goal_sentence(table: pd.DataFrame) -> str:
    p = table[table["suite"] == "paper"] if "suite" in table else table.iloc[0:0]
    if p.empty or "success" not in p:
        return ""
    n = p["scenario"].nunique()
    per = p.groupby("method")["success"].apply(
        lambda s: int((pd.to_numeric(s, errors="coerce") >= 1.0).sum())
    )
    groups = [
        f"{k} of {n}: {_names(sorted(per[per == k].index))}"
        for k in range(n, -1, -1)
        if (per == k).any()
    ]
    return (
        f"**The goal.** Reached and held the grasp pose in the paper suite's {n} trials ("
        + ", ".join(sorted(p["scenario"].unique()))
        + ") -- "
        + "; ".join(groups)
        + "."
    )


def _constraint_sentence(table: pd.DataFrame) -> str:
    ok = table[table["status"] == "ok"]
    if ok.empty or "viol_norm_max" not in ok:
        return ""
    worst = ok.groupby("method")["viol_norm_max"].max().astype(float).sort_values()
    clean = [str(m) for m, v in worst.items() if v <= 1e-9]
    top = worst[worst > 1e-9].sort_values(ascending=False).head(3)
    failed = table[table["status"] != "ok"]
    text = (
        f"**The constraints.** Every inequality within its hard bound in every run: "
        f"{_names(clean)}; largest excursions (in bands past the bound): "
        + (", ".join(f"`{m}` {_g(float(v))}" for m, v in top.items()) or "none")
    )
    if not failed.empty:
        text += f"; {len(failed)} run(s) did not finish (" + _names(sorted(set(failed["method"])))
        text += ", reasons in the tables)"
    return text + "."


def _cost_sentence(table: pd.DataFrame, root: Path) -> str:
    medians: dict[str, float] = {}
    where = ""
    try:
        perf = json.loads((root / "perf.json").read_text())
        for r in perf.get("methods") or []:
            med = r.get("median_us") if isinstance(r, dict) else None
            if isinstance(med, int | float) and math.isfinite(med) and r.get("ok", True):
                medians[str(r["name"])] = float(med)
        where = "`bench perf`, one Stack, same process"
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        medians = {}
    if not medians and "solve_median_us" in table:
        ps = table[(table["scenario"] == "paper_sim") & (table["status"] == "ok")]
        medians = ps.groupby("method")["solve_median_us"].median().astype(float).to_dict()
        where = "the runs' own timings on `paper_sim`"
    ref = medians.get(REFERENCE_METHOD)
    if not medians or not ref:
        return ""
    order = sorted(medians.items(), key=lambda kv: kv[1])
    fast = ", ".join(f"`{m}` {v / ref:.1f}x" for m, v in order[:3])
    slow = ", ".join(f"`{m}` {v / ref:.0f}x" for m, v in order[-3:][::-1])
    return (
        f"**The cost.** Median solve time relative to `{REFERENCE_METHOD}` ({ref:.0f} us; "
        f"{where}): fastest {fast}; slowest {slow}."
    )


def findings_section(table: pd.DataFrame, root: Path, figs: dict[str, Any]) -> str:
    """The "Findings" section placed first in the report (empty for an empty table, or one
    without statuses)."""
    if table.empty or "status" not in table:
        return ""
    sentences = [
        s
        for s in (
            *_continuity_sentences(table),
            _goal_sentence(table),
            _constraint_sentence(table),
            _cost_sentence(table, root),
        )
        if s
    ]
    if not sentences:
        return ""
    text = (
        "## Findings\n\n_Generated from the tables below; every number is in them, every "
        "step's mechanism in the jump anatomy section._\n\n"
        + "\n".join(f"{i}. {s}" for i, s in enumerate(sentences, 1))
        + "\n"
    )
    if "continuity" in figs:
        text += f"\n![continuity]({figs['continuity']})\n"
    return text
