"""Report section: the real IK libraries against the project's imitation, ``weighted_qp``.

Generated from the results table only. For each scenario it lists success, the largest
normalized violation, the largest joint-rate step and the median solve time of every
library method beside ``weighted_qp``, and states the mechanisms by which the imitation
differs (they follow from the formulations, see the README's methods table): hard
control-barrier constraints instead of slack-weighted rows that enter only inside their
band, a joint velocity box, and one SE(3) frame error instead of separate position and
attitude levels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from bench.registry import register_report_section

IMITATION = "weighted_qp"
FAMILY = "IK library (weighted QP)"
COLUMNS = (
    ("success", "success", "mean"),
    ("viol_norm_max", "max violation [bands]", "max"),
    ("max_jump_qdot", "max qdot step [rad/s]", "max"),
    ("solve_median_us", "solve median [us]", "median"),
)
MECHANISMS = (
    "the libraries keep every inequality as a hard control-barrier constraint "
    "(`dh/dt >= -gamma h`), where `weighted_qp` adds a slack-weighted row only once the "
    "objective is inside its band or past its bound, so the imitation trades small excursions "
    "for progress on the goal; the libraries bound each joint rate by a velocity box "
    "(1 rad/s), which `weighted_qp` does not; their frame task uses one SE(3) error of the "
    "grasp frame, where the Stack has separate position and attitude levels; with their "
    "default small damping (1e-3) the arm's spare degree of freedom is almost free, so "
    "`pink` and `mink` switch between the faces of the velocity box, which the `.damped` "
    "variants (cost 0.1) remove"
)


def _rows(table: pd.DataFrame) -> pd.DataFrame:
    fam = table.get("family", pd.Series("", index=table.index))
    keep = (table["method"] == IMITATION) | (fam == FAMILY)
    return table[keep & (table["status"] == "ok")]


def _markdown(df: pd.DataFrame) -> str:
    def cell(v: Any) -> str:
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


@register_report_section("ik_libraries")
def ik_libraries_section(root: str | Path, table: pd.DataFrame) -> str:
    """Markdown: per scenario, the libraries beside their imitation (empty without both)."""
    g = _rows(table)
    if g.empty or IMITATION not in set(g["method"]) or len(set(g["method"])) < 2:
        return ""
    out = [
        "## IK libraries against their imitation\n",
        "`pink` and `mink` run the real libraries' `solve_ik`; `weighted_qp` is the "
        f"project's imitation of their practice. Where they differ, and why: {MECHANISMS}.\n",
    ]
    for scen, gs in g.groupby("scenario", sort=False):
        agg: dict[str, Any] = {}
        for col, label, how in COLUMNS:
            if col in gs:
                agg[label] = gs.groupby("method")[col].agg(how)
        frame = pd.DataFrame(agg)
        timed = IMITATION in frame.index and "solve median [us]" in frame
        ref = frame.loc[IMITATION, "solve median [us]"] if timed else None
        if ref:
            frame[f"solve / {IMITATION}"] = frame["solve median [us]"] / ref
        out.append(f"### {scen}\n")
        out.append(_markdown(frame.reset_index().rename(columns={"index": "method"})))
    return "\n".join(out) + "\n"
