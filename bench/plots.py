"""Figures (PNG, matplotlib, Agg backend): the paper's figures 6-8 and comparisons.

All functions take traces / tables already loaded and write one PNG; nothing reruns.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

CAMERA_WORDS = ("camera", "centr", "distance", "height", "xi", "horizontal")


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _cols(trace: pd.DataFrame, prefix: str) -> list[str]:
    return [c for c in trace.columns if c.startswith(prefix)]


def _is_joint(name: str) -> bool:
    return "joint" in name


def fig6_activations(trace: pd.DataFrame, title: str, path: Path) -> Path:
    """Paper fig. 6: activation histories; (a) camera, manipulability and elbow objectives,
    (b) joint limits. Uses the method's ``diag/alpha/<objective>`` diagnostics."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    t = trace["time"]
    alphas = _cols(trace, "diag/alpha/")
    if not alphas:
        for ax in axes:
            ax.text(
                0.5,
                0.5,
                "this method exposes no activations",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
    for c in alphas:
        name = c[len("diag/alpha/") :]
        ax = axes[1] if _is_joint(name) else axes[0]
        y = trace[c].to_numpy(dtype=float)
        if _is_joint(name) and np.nanmax(np.abs(y)) <= 0:
            continue
        ax.plot(t, y, label=name, lw=1.2)
    if alphas and not axes[1].get_lines():
        axes[1].text(
            0.5,
            0.5,
            "no joint entered its activation band",
            ha="center",
            va="center",
            transform=axes[1].transAxes,
        )
    axes[0].set_title("(a) camera, manipulability and elbow objectives")
    axes[1].set_title("(b) joint limits (active ones)")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper right")
    axes[0].set_ylabel("activation alpha")
    fig.suptitle(f"Fig. 6 — activation functions: {title}")
    return _save(fig, path)


def fig7_manipulability_joints(
    trace: pd.DataFrame,
    title: str,
    path: Path,
    mu_name: str,
    joint_lower: Sequence[float],
    joint_upper: Sequence[float],
) -> Path:
    """Paper fig. 7: (a) manipulability with its hard bound and activation start, (b) joint
    positions with their limits."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    t = trace["time"]
    if f"obj/{mu_name}" in trace:
        axes[0].plot(t, trace[f"obj/{mu_name}"], label="mu", color="k")
        b = float(trace[f"bound/{mu_name}"].iloc[0])
        band = float(trace[f"band/{mu_name}"].iloc[0])
        axes[0].axhline(b, color="r", ls="--", label=f"hard bound {b:g}")
        axes[0].axhline(b + band, color="orange", ls=":", label=f"activation from {b + band:g}")
        axes[0].legend(fontsize=8)
    axes[0].set_title("(a) manipulability")
    axes[0].set_xlabel("time [s]")
    qcols = _cols(trace, "q/")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, c in enumerate(qcols):
        col = colors[j % len(colors)]
        axes[1].plot(t, trace[c], label=c[2:], color=col)
        axes[1].axhline(joint_lower[j], color=col, ls=":", lw=0.7)
        axes[1].axhline(joint_upper[j], color=col, ls=":", lw=0.7)
    axes[1].set_title("(b) joint positions (dotted: limits)")
    axes[1].set_xlabel("time [s]")
    axes[1].set_ylabel("[rad]")
    axes[1].legend(fontsize=7, ncol=4)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"Fig. 7 — {title}")
    return _save(fig, path)


def fig8_velocities(trace: pd.DataFrame, title: str, path: Path) -> Path:
    """Paper fig. 8: (a) commanded joint rates qdot, (b) vehicle velocity command and
    measurement."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    t = trace["time"]
    for c in _cols(trace, "qdot_cmd/"):
        axes[0].plot(t, trace[c], label=c.split("/")[1], lw=1)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, c in enumerate(_cols(trace, "v_cmd/")):
        dof = c.split("/")[1]
        axes[1].plot(t, trace[c], label=f"{dof} cmd", color=colors[j % len(colors)], lw=1.2)
        if f"v_true/{dof}" in trace:
            axes[1].plot(
                t,
                trace[f"v_true/{dof}"],
                color=colors[j % len(colors)],
                lw=0.7,
                ls="--",
                label=f"{dof} actual",
            )
    axes[0].set_title("(a) joint velocity reference qdot [rad/s]")
    axes[1].set_title("(b) vehicle velocity reference v (dashed: actual)")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle(f"Fig. 8 — {title}")
    return _save(fig, path)


def cpu_time_distributions(traces: Mapping[str, pd.DataFrame], title: str, path: Path) -> Path:
    """Box plot of per-tick ``solve`` wall time per method [us], log scale."""
    names = [n for n, tr in traces.items() if "solve_ns" in tr and len(tr)]
    data = [traces[n]["solve_ns"].to_numpy(dtype=float) / 1e3 for n in names]
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(names) + 2), 4))
    if data:
        ax.boxplot(data, showfliers=False, whis=(1, 99))
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right")
        ax.set_yscale("log")
    ax.set_ylabel("solve time per tick [us] (whiskers p1-p99)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


def violation_vs_jump(table: pd.DataFrame, path: Path) -> Path:
    """Scatter of the largest normalized violation against the largest qdot jump, per run."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ok = table[table["status"] == "ok"] if "status" in table else table
    for m, g in ok.groupby("method"):
        if "viol_norm_max" in g and "max_jump_qdot" in g:
            ax.scatter(g["max_jump_qdot"], g["viol_norm_max"], label=m, s=25, alpha=0.8)
    ax.set_xscale("symlog", linthresh=1e-3)
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("max step jump of qdot [rad/s]")
    ax.set_ylabel("max violation / band [1]")
    ax.set_title("constraint violation against continuity (one point per run)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    return _save(fig, path)


def ee_error_over_time(traces: Mapping[str, pd.DataFrame], title: str, path: Path) -> Path:
    """End-effector position error over time, one line per method (log scale)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, tr in traces.items():
        if "ee_pos_err" in tr and len(tr):
            ax.plot(tr["time"], tr["ee_pos_err"], label=name, lw=1.2)
    ax.axhline(0.02, color="k", ls=":", lw=0.8, label="2 cm")
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("end-effector position error [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return _save(fig, path)


def centralized_vs_dp(traces: Mapping[str, pd.DataFrame], title: str, path: Path) -> Path:
    """Under current: end-effector error and vehicle command vs actual, centralized vs DP."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for name, tr in traces.items():
        if not len(tr):
            continue
        axes[0].plot(tr["time"], tr["ee_pos_err"], label=name)
        for dof in ("u", "v"):
            if f"v_cmd/{dof}" in tr:
                axes[1].plot(
                    tr["time"],
                    tr[f"v_cmd/{dof}"] - tr[f"v_true/{dof}"],
                    label=f"{name}: {dof} cmd - actual",
                    lw=0.8,
                )
    axes[0].set_yscale("log")
    axes[0].set_title("end-effector position error [m]")
    axes[1].set_title("vehicle tracking error [m/s]")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    return _save(fig, path)


def continuity_sweep(points: pd.DataFrame, path: Path) -> Path:
    """log(max jump of qdot) against log(control period) per method, with fitted slopes."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m, g in points.groupby("method"):
        g = g.sort_values("dt")
        ax.loglog(g["dt"], g["max_jump_qdot"], "o-", label=m)
    ax.set_xlabel("control period dt [s]")
    ax.set_ylabel("max step jump of qdot [rad/s]")
    ax.set_title("continuity: jump vs control period (slope ~1 continuous, ~0 jumps)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return _save(fig, path)


def cost_curves(cc: Mapping[str, object], path: Path) -> Path:
    """Median solve time against levels and columns (``bench perf --sections cost``).

    The compiled methods only (the ``.numpy`` references are in the table); colours from
    tab20 with a line style per group of 20, the legend beside the panels; a failed point
    (NaN) leaves a gap.
    """
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    methods = cc["methods"]
    assert isinstance(methods, Mapping)
    names = [n for n in sorted(methods) if not n.endswith(".numpy")]
    cmap = plt.get_cmap("tab20")
    for i, name in enumerate(names):
        r = methods[name]
        style = {"color": cmap(i % 20), "linestyle": ("-", "--", ":")[i // 20 % 3]}
        axes[0].loglog(cc["levels"], r["levels_us"], marker="o", ms=3, label=name, **style)
        axes[1].loglog(cc["columns"], r["columns_us"], marker="o", ms=3, **style)
    axes[0].set_xlabel("levels (11 columns)")
    axes[1].set_xlabel("columns (10 levels)")
    for ax in axes:
        ax.set_ylabel("median solve time [us]")
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    axes[1].legend(
        handles,
        labels,
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        fontsize=7,
        ncol=2,
        frameon=False,
    )
    fig.suptitle("cost growth on synthetic stacks with the paper's structure")
    return _save(fig, path)
