"""Reproduction of the paper's claims (section 6 and section 4.3), checked on saved runs.

Each claim is evaluated from the results table of a folder (per-run rows carry the extrema
and activation maxima it needs, so traces are not required); the report states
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

import pandas as pd

from bench.metrics import continuity_exponent
from bench.registry import register_report_section

CONTINUITY_THRESHOLD = 0.8
PAPER_METHODS = ("simetti", "simetti_dp")


def _row(table: pd.DataFrame, scenario: str, method: str) -> pd.Series | None:
    g = table[(table["scenario"] == scenario) & (table["method"] == method)]
    g = g[g["status"] == "ok"] if "status" in g else g
    if g.empty:
        return None
    return g.sort_values("seed").iloc[0]


def _get(r: pd.Series, key: str) -> float:
    v = r.get(key, math.nan)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("holds" if ok else "**fails**")


def _joint_limit_claim(r: pd.Series, where: str) -> list[tuple[str, str, str]]:
    jl = sorted({str(k)[len("viol/") :] for k in r.index if str(k).startswith("viol/joint_limit_")})
    if not jl:
        return []
    alphas = {n: _get(r, f"alpha_max/{n}") for n in jl}
    alphas = {n: a for n, a in alphas.items() if math.isfinite(a) and a > 0.0}
    worst = max(alphas, key=lambda n: alphas[n]) if alphas else "none"
    amax = alphas.get(worst, 0.0)
    passed = max(_get(r, f"viol/{n}") for n in jl)
    ok = amax > 0.0 and passed <= 0.0
    return [
        (
            "a joint nears its limit, its activation rises, never passes" + where,
            _verdict(ok),
            f"most active: {worst} (max alpha {amax:.3f}); largest excursion past a "
            f"joint-limit bound {max(passed, 0.0):.2e} rad"
            + ("" if amax > 0 else "; no joint enters its activation band in this scenario"),
        )
    ]


def _claims_for(r: pd.Series, method: str, table: pd.DataFrame) -> list[tuple[str, str, str]]:
    rows: list[tuple[str, str, str]] = []
    # 1. manipulability
    mu_min = _get(r, "min/manipulability")
    if math.isfinite(mu_min):
        amax = _get(r, "alpha_max/manipulability")
        ok = mu_min >= 0.05 and (not math.isfinite(amax) or 0.0 < amax < 1.0)
        rows.append(
            (
                "manipulability >= 0.05 with 0 < alpha_mu < 1",
                _verdict(ok),
                f"min mu = {mu_min:.4f}; max alpha_mu = {amax:.3f}",
            )
        )
    # 2. joint limits
    rows.extend(_joint_limit_claim(r, ""))
    jr = _row(table, "joint_limits", method)
    if jr is not None:
        rows.extend(_joint_limit_claim(jr, " (same claim on the `joint_limits` stress scenario)"))
    # 3. elbow
    a = _get(r, "alpha_max/elbow_angle")
    if math.isfinite(a):
        rows.append(
            ("elbow activation stays below 1", _verdict(a < 1.0), f"max alpha_psi = {a:.3f}")
        )
    # 4. continuity
    c = table[
        table["scenario"].str.startswith("continuity_")
        & (table["method"] == method)
        & (table["status"] == "ok")
    ]
    step_note = (
        f"largest qdot step {_get(r, 'max_jump_qdot'):.2e} rad/s: "
        f"{_get(r, 'max_jump_qdot_vehicle_ticks'):.2e} at the 10 Hz vehicle/navigation "
        f"updates, {_get(r, 'max_jump_qdot_other_ticks'):.2e} elsewhere; largest v step "
        f"{_get(r, 'max_jump_v'):.2e} m/s"
    )
    if len(c) >= 2 and "control_rate" in c:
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
    ok = bool(r.get("success", False))
    rows.append(
        (
            "end-effector reaches the grasp pose within 60 s",
            _verdict(ok),
            f"final error {_get(r, 'final_pos_err'):.4f} m / {_get(r, 'final_rot_err'):.4f} rad; "
            f"time to reach {_get(r, 'time_to_reach'):.1f} s",
        )
    )
    return rows


@register_report_section("paper_reproduction")
def reproduction_section(root: str | Path, table: pd.DataFrame) -> str:
    """Markdown section: each claim, holds/fails, and the measured figure (from the table)."""
    out = [
        "## Reproduction of the paper\n",
        "Each claim of the paper's section 6 (and the section 4.3 claim) checked on the "
        "runs of this folder; the figures are measured, the verdicts follow from them.\n",
    ]
    any_rows = False
    for m in PAPER_METHODS:
        r = _row(table, "paper_sim", m)
        if r is None:
            continue
        any_rows = True
        out.append(f"### Section 6 claims, `{m}` on `paper_sim`\n")
        out.append("| claim | verdict | measured |\n|---|---|---|")
        for claim, verdict, fig in _claims_for(r, m, table):
            out.append(f"| {claim} | {verdict} | {fig} |")
        out.append("")
    rows = {m: _row(table, "harbour", m) for m in PAPER_METHODS}
    if all(r is not None for r in rows.values()):
        any_rows = True
        out.append("### Section 4.3 claim on `harbour`: DP rejects vehicle disturbances better\n")
        stats = {
            m: (_get(r, "ee_pos_err_mean_2nd_half"), _get(r, "final_pos_err"))
            for m, r in rows.items()
            if r is not None
        }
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
