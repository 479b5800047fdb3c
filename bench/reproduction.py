"""Reproduction of the paper's claims (section 6 and section 4.3), checked on saved runs.

Each claim is evaluated from the traces and table of a results folder; the report states
whether it holds with the measured figure beside it, failures included. Nothing here runs
a simulation.

Claims for ``simetti`` and ``simetti_dp`` on ``paper_sim`` (section 6):

1. manipulability never falls below its hard bound (0.05) while its activation becomes
   nonzero but stays below 1;
2. a joint approaches its limit, its activation rises, and it never passes the limit;
3. the elbow activation stays below 1;
4. qdot and v are continuous: continuity exponent >= 0.8 on the ``continuity`` suite (when
   it is in the folder), and the largest steps, which come with the 10 Hz vehicle updates;
5. the end-effector reaches the grasp pose within the run (2 cm, 0.05 rad).

And on ``harbour`` (section 4.3): the DP coordinator's end-effector error under current and
tracking error is smaller than the centralized method's (mean error over the second half of
the run, and final error).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from bench.metrics import continuity_exponent
from bench.results import ResultsDir

CONTINUITY_THRESHOLD = 0.8
PAPER_METHODS = ("simetti", "simetti_dp")


def _trace(root: Path, table: pd.DataFrame, scenario: str, method: str) -> pd.DataFrame | None:
    g = table[(table["scenario"] == scenario) & (table["method"] == method)]
    if g.empty:
        return None
    r = g.sort_values("seed").iloc[0]
    if "run_id" not in r or pd.isna(r["run_id"]):
        return None
    return ResultsDir(root).load_trace(str(r["run_id"]))


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("holds" if ok else "**fails**")


def _claims_for(tr: pd.DataFrame, method: str, table: pd.DataFrame) -> list[tuple[str, str, str]]:
    rows: list[tuple[str, str, str]] = []
    # 1. manipulability
    if "obj/manipulability" in tr:
        mu = tr["obj/manipulability"].to_numpy(dtype=float)
        bound = float(tr["bound/manipulability"].iloc[0])
        a = tr.get("diag/alpha/manipulability")
        amax = float(np.nanmax(a)) if a is not None else float("nan")
        ok = bool(mu.min() >= bound) and (a is None or (0.0 < amax < 1.0))
        fig = f"min mu = {mu.min():.4f} (bound {bound:g}); max alpha_mu = {amax:.3f}"
        rows.append(("manipulability >= 0.05 with 0 < alpha_mu < 1", _verdict(ok), fig))
    # 2. joint limits
    jl = [c[4:] for c in tr.columns if c.startswith("obj/joint_limit_")]
    if jl:
        worst_alpha, worst_name, passed = 0.0, "-", 0.0
        for name in jl:
            a = tr.get(f"diag/alpha/{name}")
            if a is not None and float(np.nanmax(a)) > worst_alpha:
                worst_alpha, worst_name = float(np.nanmax(a)), name
            v = tr[f"obj/{name}"].to_numpy(dtype=float)
            b = float(tr[f"bound/{name}"].iloc[0])
            exc = (b - v) if name.endswith("lower") else (v - b)
            passed = max(passed, float(np.max(exc)))
        ok = worst_alpha > 0.0 and passed <= 0.0
        fig = (
            f"most active: {worst_name} (max alpha {worst_alpha:.3f}); largest excursion past "
            f"a joint-limit bound {max(passed, 0.0):.2e} rad"
        )
        rows.append(
            ("a joint nears its limit, its activation rises, never passes", _verdict(ok), fig)
        )
    # 3. elbow
    a = tr.get("diag/alpha/elbow_angle")
    if a is not None:
        amax = float(np.nanmax(a))
        rows.append(
            ("elbow activation stays below 1", _verdict(amax < 1.0), f"max alpha_psi = {amax:.3f}")
        )
    # 4. continuity
    c = table[
        table["scenario"].str.startswith("continuity_")
        & (table["method"] == method)
        & (table["status"] == "ok")
    ]
    jumps = tr[[k for k in tr.columns if k.startswith("qdot_cmd/")]].diff().abs().max(axis=1)
    vt = tr["vehicle_tick"].to_numpy(dtype=bool)
    jq = jumps.to_numpy(dtype=float)
    at_vt = float(np.nanmax(jq[vt])) if vt.any() else float("nan")
    off_vt = float(np.nanmax(jq[~vt])) if (~vt).any() else float("nan")
    step_note = (
        f"largest qdot step {np.nanmax(jq):.2e} rad/s; at vehicle/vision updates "
        f"{at_vt:.2e}, elsewhere {off_vt:.2e}"
    )
    if len(c) >= 2:
        g = c.groupby("control_rate")["max_jump_qdot"].max()
        expo = continuity_exponent(1.0 / g.index.to_numpy(dtype=float), g.to_numpy(dtype=float))
        rows.append(
            (
                f"qdot continuous: continuity exponent >= {CONTINUITY_THRESHOLD}",
                _verdict(bool(expo >= CONTINUITY_THRESHOLD)),
                f"exponent {expo:.2f} over {len(g)} rates; {step_note}",
            )
        )
    else:
        rows.append(("qdot continuous (continuity suite not in this folder)", "n/a", step_note))
    # 5. reach
    r = table[(table["scenario"] == "paper_sim") & (table["method"] == method)]
    if not r.empty:
        rr = r.sort_values("seed").iloc[0]
        ok = bool(rr.get("success", False))
        fig = (
            f"final error {float(rr.get('final_pos_err', math.nan)):.4f} m / "
            f"{float(rr.get('final_rot_err', math.nan)):.4f} rad; time to reach "
            f"{float(rr.get('time_to_reach', math.nan)):.1f} s"
        )
        rows.append(("end-effector reaches the grasp pose within 60 s", _verdict(ok), fig))
    return rows


def reproduction_section(root: str | Path, table: pd.DataFrame) -> str:
    """Markdown section: each claim, holds/fails, and the measured figure."""
    root = Path(root)
    out = ["## Reproduction of the paper\n"]
    any_rows = False
    for m in PAPER_METHODS:
        tr = _trace(root, table, "paper_sim", m)
        if tr is None:
            continue
        any_rows = True
        out.append(f"### Section 6 claims, `{m}` on `paper_sim`\n")
        out.append("| claim | verdict | measured |\n|---|---|---|")
        for claim, verdict, fig in _claims_for(tr, m, table):
            out.append(f"| {claim} | {verdict} | {fig} |")
        out.append("")
    trs = {m: _trace(root, table, "harbour", m) for m in PAPER_METHODS}
    if all(t is not None and len(t) for t in trs.values()):
        any_rows = True
        out.append("### Section 4.3 claim on `harbour`: DP rejects vehicle disturbances better\n")
        stats = {}
        for m, t in trs.items():
            assert t is not None
            half = t[t["time"] >= t["time"].iloc[-1] / 2]
            stats[m] = (float(half["ee_pos_err"].mean()), float(t["ee_pos_err"].iloc[-1]))
        ok = stats["simetti_dp"][0] < stats["simetti"][0]
        out.append("| method | mean ee error, 2nd half [m] | final ee error [m] |\n|---|---|---|")
        for m, (mean, fin) in stats.items():
            out.append(f"| {m} | {mean:.4f} | {fin:.4f} |")
        out.append(
            f"\nVerdict: the DP coordinator's error is "
            f"{'smaller' if ok else '**not smaller**'} than the centralized method's "
            f"({stats['simetti_dp'][0]:.4f} vs {stats['simetti'][0]:.4f} m).\n"
        )
    if not any_rows:
        return ""
    return "\n".join(out) + "\n"
