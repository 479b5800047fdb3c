"""The harness end to end on short runs: outputs, resume, fault isolation, determinism."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.executors import LocalExecutor
from bench.runner import TIMING_COLUMNS, RunSpec, run
from bench.sweep import SweepConfig, SweepError, run_sweep

HERE = Path(__file__).resolve().parent
FAULTY = str(HERE / "plugins" / "faulty.py")
ROOT = HERE.parent


@pytest.mark.slow
def test_smoke_suite_through_the_command_line_writes_every_output(tmp_path):
    out = tmp_path / "smoke"
    cmd = [
        sys.executable,
        "-m",
        "bench",
        "run",
        "--suite",
        "smoke",
        "--duration",
        "1.0",
        "--out",
        str(out),
        "--no-progress",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    table = pd.read_csv(out / "results.csv")
    assert set(table["scenario"]) == {"smoke_paper", "smoke_harbour"}
    assert (out / "results.parquet").exists()
    meta = json.loads((out / "meta.json").read_text())
    assert meta["machine"]["packages"]["mujoco"]
    assert "commit" in meta["machine"]
    traces = list((out / "traces").glob("*.parquet"))
    assert len(traces) == len(table)
    report = (out / "report.md").read_text()
    for m in table["method"].unique():
        assert m in report
    figs = list((out / "figures").glob("*.png"))
    assert any(p.name.startswith("fig6__") for p in figs)
    assert any(p.name.startswith("cpu__") for p in figs)
    # the report regenerates from saved results without rerunning
    (out / "report.md").unlink()
    res = subprocess.run(
        [sys.executable, "-m", "bench", "report", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert (out / "report.md").exists()
    # without traces (as in the committed results/) the report keeps the figures drawn before
    import shutil

    shutil.rmtree(out / "traces")
    res = subprocess.run(
        [sys.executable, "-m", "bench", "report", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "figures/fig6__smoke_paper__simetti.png" in (out / "report.md").read_text()


def _cfg(methods, **kw):
    return SweepConfig(
        suite="smoke",
        scenarios=("smoke_paper",),
        methods=tuple(methods),
        duration=kw.pop("duration", 0.5),
        **kw,
    )


def test_resume_completes_the_rest_without_redoing_finished_runs(tmp_path):
    first = run_sweep(_cfg([f"{FAULTY}:Zero"], seeds=2), tmp_path, progress=False, report=False)
    assert first["ran"] == 2
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.json")}
    # simulate an interrupted sweep: one more method never ran, one run's row was lost
    lost = sorted((tmp_path / "runs").glob("*.json"))[0]
    lost.unlink()
    second = run_sweep(
        _cfg([f"{FAULTY}:Zero", "simetti"], seeds=2), tmp_path, progress=False, report=False
    )
    assert second["skipped"] == 1 and second["ran"] == 3
    for p in (tmp_path / "runs").glob("*.json"):
        if p.name in stamps and p.name != lost.name:
            assert p.stat().st_mtime_ns == stamps[p.name]
    assert len(pd.read_csv(tmp_path / "results.csv")) == 4


def test_faults_give_failed_rows_and_the_sweep_goes_on(tmp_path):
    methods = [f"{FAULTY}:{c}" for c in ("RaiseAtStep", "ReturnNaN", "KillWorker", "Zero")]
    cfg = _cfg(methods, time_limit=120.0, method_params={m: {"step": 3} for m in methods[:3]})
    summary = run_sweep(cfg, tmp_path, executor=LocalExecutor(2), progress=False, report=False)
    assert summary["ran"] == 4
    t = pd.read_csv(tmp_path / "results.csv").set_index("method")
    row = {m.split(":")[1]: t.loc[m] for m in methods}
    assert row["RaiseAtStep"]["status"] == "failed"
    assert "deliberate failure" in row["RaiseAtStep"]["reason"]
    assert row["ReturnNaN"]["status"] == "failed" and "non-finite" in row["ReturnNaN"]["reason"]
    assert row["KillWorker"]["status"] == "failed" and "exit code 7" in row["KillWorker"]["reason"]
    assert row["Zero"]["status"] == "ok"


@pytest.mark.slow  # waits out its run limit in a sweep of its own (4 s)
def test_a_hanging_method_times_out_and_its_row_says_so(tmp_path):
    # alone in its sweep with a short limit, so that no other run can be cut by a slow host
    hang = f"{FAULTY}:Hang"
    cfg = _cfg([hang], time_limit=3.0, method_params={hang: {"step": 3}})
    summary = run_sweep(cfg, tmp_path, executor=LocalExecutor(1), progress=False, report=False)
    assert summary["ran"] == 1
    row = pd.read_csv(tmp_path / "results.csv").set_index("method").loc[hang]
    assert row["status"] == "timeout"


def test_same_seed_gives_identical_traces_apart_from_timing():
    spec = RunSpec.create("smoke", "smoke_harbour", "simetti", seed=3, duration=1.0)
    a, b = run(spec).trace, run(spec).trace
    cols = [c for c in a.columns if c not in TIMING_COLUMNS]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    c = run(RunSpec.create("smoke", "smoke_harbour", "simetti", seed=4, duration=1.0)).trace
    assert not np.array_equal(a["v_meas/u"].to_numpy(), c["v_meas/u"].to_numpy())


def test_bad_selection_is_rejected_before_anything_runs(tmp_path):
    with pytest.raises(SweepError, match="available"):
        run_sweep(SweepConfig(suite="nope"), tmp_path / "a", progress=False)
    with pytest.raises(SweepError, match="available"):
        run_sweep(_cfg(["no_such_method"]), tmp_path / "b", progress=False)
    with pytest.raises(SweepError, match="available"):
        run_sweep(
            SweepConfig(suite="smoke", scenarios=("atlantis",)), tmp_path / "c", progress=False
        )
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_a_folder_of_another_configuration_is_refused(tmp_path):
    run_sweep(_cfg([f"{FAULTY}:Zero"]), tmp_path, progress=False, report=False)
    with pytest.raises(SweepError, match="different configuration"):
        run_sweep(_cfg([f"{FAULTY}:Zero"], duration=0.3), tmp_path, progress=False, report=False)
    # --force overwrites
    s = run_sweep(
        _cfg([f"{FAULTY}:Zero"], duration=0.3), tmp_path, progress=False, report=False, force=True
    )
    assert s["ran"] == 1


@pytest.mark.slow
def test_dask_executor_gives_the_same_table_as_the_local_one(tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg = _cfg(["simetti", f"{FAULTY}:Zero"], duration=0.5)
    run_sweep(cfg, tmp_path / "local", progress=False, report=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        from bench.executors import DaskExecutor

        run_sweep(
            cfg,
            tmp_path / "dask",
            executor=DaskExecutor(cluster.scheduler_address),
            progress=False,
            report=False,
        )
    a = pd.read_csv(tmp_path / "local" / "results.csv")
    b = pd.read_csv(tmp_path / "dask" / "results.csv")
    keep = [
        "suite",
        "scenario",
        "method",
        "seed",
        "status",
        "final_pos_err",
        "max_jump_qdot",
        "viol_norm_max",
        "ticks",
    ]
    pd.testing.assert_frame_equal(a[keep], b[keep])


@pytest.mark.slow  # a forked sweep (3 s)
def test_prewarm_loads_the_objective_kernel_once_for_the_forked_runs() -> None:
    """The executors let each kind of scenario load its compiled code in the parent before
    forking runs (children inherit it instead of each loading it from numba's cache). In a
    fresh interpreter: not loaded before, loaded after, once per kind; a failure warns."""
    code = """
import warnings
from unittest import mock
from bench import executors
from bench.runner import RunSpec
from scenarios._objective_kernel import objectives_kernel
spec = RunSpec.create("smoke", "smoke_paper", "simetti")
assert not objectives_kernel.signatures
executors.prewarm([spec, spec])
assert objectives_kernel.signatures and len(executors._PREWARMED) == 1
executors._PREWARMED.clear()
with mock.patch("scenarios.objectives.ObjectiveComputer.compute", side_effect=OSError("x")):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        executors.prewarm([spec])
assert any("OSError" in str(x.message) for x in w), w
print("ok")
"""
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parent.parent,
        timeout=300,
    )
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr[-2000:]


def test_dirty_flag_ignores_the_results_folder_being_written(tmp_path: Path) -> None:
    from bench.results import is_dirty

    def git(*args: str) -> None:
        cmd = ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args]
        subprocess.run(cmd, cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "report.md").write_text("a")
    (tmp_path / "code.py").write_text("a")
    (tmp_path / "my file.py").write_text("a")
    git("init", "-q")
    git("add", "-A")
    git("commit", "-qm", "init")
    res = tmp_path / "results"
    assert not is_dirty(tmp_path) and not is_dirty(tmp_path, exclude=res)
    (res / "report.md").write_text("b")  # the sweep's own output
    assert is_dirty(tmp_path) and not is_dirty(tmp_path, exclude=res)
    (tmp_path / "my file.py").write_text("b")  # a quoted name outside
    assert is_dirty(tmp_path, exclude=res)
    git("checkout", "--", "my file.py")
    git("mv", "code.py", "results/code.py")  # a rename from outside into the folder
    assert is_dirty(tmp_path, exclude=res)
    assert not is_dirty(tmp_path / "nowhere")  # not a git work tree
