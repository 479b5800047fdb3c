"""Results that cannot lie or be lost: the folder lock, configuration and source hashes,
no leftovers after an error, children that die with their parent, Ctrl-C, broken pipes,
and an unstable method that must fail."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench import cli
from bench.contract import Command, Method, Stack
from bench.lock import LOCK_NAME, FolderLock

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FAULTY = HERE / "plugins" / "faulty.py"
SWEEP = ["run", "--suite", "smoke", "--scenarios", "smoke_paper", "--no-progress"]
ZERO = (
    "import numpy as np\n"
    "from bench.contract import Command, Method\n"
    "class M(Method):\n"
    "    def solve(self, stack):\n"
    "        return Command(np.zeros(stack.n_arm), np.zeros(stack.n_vehicle))\n"
)


def call(argv: list[str]) -> tuple[int, str]:
    """``bench.cli.main(argv)`` in this process: (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, err.getvalue()


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Sweeps without simulation (an instant trace per run) and reports without figures."""
    from bench import executors, report, results
    from bench.results import ResultsDir, trace_to_bytes

    ran: list[str] = []

    def fake_map(self: object, specs: list) -> object:
        for s in specs:
            ran.append(s.run_id)
            tr = pd.DataFrame({"time": [0.01, 0.02]})
            yield (
                s,
                ({**s.key(), "status": "ok", "reason": "", "success": True}, trace_to_bytes(tr)),
            )

    def stub_report(root: Path, figures: str = "paper") -> Path:
        ResultsDir(root).write_table()
        (Path(root) / "report.md").write_text("stub\n")
        return Path(root) / "report.md"

    monkeypatch.setattr(executors.LocalExecutor, "map", fake_map)
    monkeypatch.setattr(report, "write_report", stub_report)
    monkeypatch.setattr(results, "machine_info", lambda exclude=None: {"commit": "test"})
    return ran


def _argv(tmp: Path, *extra: str, seeds: int = 2, duration: str = "0.2") -> list[str]:
    method = tmp / "zero.py"
    if not method.exists():
        method.write_text(ZERO)
    out = ["--out", str(tmp / "out"), "--seeds", str(seeds), "--duration", duration]
    return [*SWEEP, "--methods", f"{method}:M", *out, *extra]


# --- the lock ------------------------------------------------------------------------


def test_a_second_sweep_into_a_locked_folder_says_so_and_writes_nothing(tmp_path, fake):
    out = tmp_path / "out"
    with FolderLock(out):
        code, err = call(_argv(tmp_path))
        assert code == 2
        assert f"is being written by another sweep (pid {os.getpid()}" in err
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]
    assert fake == [] and not (out / LOCK_NAME).exists()


def test_a_stale_lock_of_a_dead_process_is_taken_over_in_one_line(tmp_path, fake):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True
    )
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text(json.dumps({"pid": int(dead.stdout), "host": "x"}))
    code, err = call(_argv(tmp_path))
    assert code == 0, err
    assert f"took over the stale lock of {out} (pid {int(dead.stdout)} is no longer" in err
    assert len(fake) == 2 and not (out / LOCK_NAME).exists()


# --- configurations and sources -----------------------------------------------------------


def test_a_folder_never_mixes_two_configurations(tmp_path, fake):
    out = tmp_path / "out"
    assert call(_argv(tmp_path, seeds=2))[0] == 0
    code, err = call(_argv(tmp_path, seeds=2, duration="0.3"))
    assert code == 2 and "holds results of a different configuration" in err
    code, err = call(_argv(tmp_path, "--force", seeds=1, duration="0.3"))
    assert code == 2 and "--force would mix two configurations" in err
    assert "1 run(s) of config hash" in err
    fake.clear()
    code, err = call(_argv(tmp_path, "--force", seeds=2, duration="0.3"))
    assert code == 0, err
    assert len(fake) == 2
    rows = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    sweep = json.loads((out / "sweep.json").read_text())
    assert {r["config_hash"] for r in rows} == {sweep["config_hash"]}


def test_editing_a_method_file_reruns_its_runs_on_resume(tmp_path, fake):
    assert call(_argv(tmp_path))[0] == 0
    fake.clear()
    assert call(_argv(tmp_path))[0] == 0
    assert fake == []  # nothing changed: every run is finished
    with (tmp_path / "zero.py").open("a") as fh:
        fh.write("# edited\n")
    assert call(_argv(tmp_path))[0] == 0
    assert len(fake) == 2


def test_editing_a_helper_the_method_imports_reruns_its_runs_on_resume(tmp_path, fake, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "zero_helper.py").write_text("GAIN = 0.0\n")
    (tmp_path / "unrelated.py").write_text("X = 1\n")
    (tmp_path / "zero.py").write_text("import zero_helper  # noqa: F401\n" + ZERO)
    assert call(_argv(tmp_path))[0] == 0
    fake.clear()
    (tmp_path / "unrelated.py").write_text("X = 2\n")  # not imported: the runs stay finished
    assert call(_argv(tmp_path))[0] == 0
    assert fake == []
    (tmp_path / "zero_helper.py").write_text("GAIN = 1.0\n")
    assert call(_argv(tmp_path))[0] == 0
    assert len(fake) == 2


def test_a_run_whose_trace_was_deleted_is_not_finished(tmp_path, fake):
    assert call(_argv(tmp_path))[0] == 0
    trace = sorted((tmp_path / "out" / "traces").glob("*.parquet"))[0]
    trace.unlink()
    fake.clear()
    code, err = call(_argv(tmp_path))
    assert code == 0 and f"traces/{trace.name} is missing; rerunning" in err
    assert fake == [trace.stem]


def test_an_error_before_the_first_run_leaves_no_folder_and_no_sidecar(tmp_path, monkeypatch):
    from bench import executors

    def broken_map(self: object, specs: list) -> object:
        raise OSError("disk on fire")
        yield  # a generator

    monkeypatch.setattr(executors.LocalExecutor, "map", broken_map)
    code, err = call(_argv(tmp_path))
    assert code == 1 and "disk on fire" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "mine.txt").write_text("keep")
    assert call(_argv(tmp_path))[0] == 1
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["mine.txt"]


def test_an_unreachable_or_malformed_dask_address_fails_fast_in_one_line():
    pytest.importorskip("distributed")
    from bench.executors import DaskExecutor, ExecutorError

    for address in ("tcp://127.0.0.1:1", "nosuch://x"):
        t0 = time.monotonic()
        with pytest.raises(ExecutorError, match="cannot reach the Dask scheduler at") as info:
            DaskExecutor(address, connect_s=1.0).check()
        assert "\n" not in str(info.value) and time.monotonic() - t0 < 20


# --- processes ---------------------------------------------------------------------------


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out |= {int(x) for x in (task / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


DEFAULT_SIGINT = (
    "import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "runpy.run_module('bench', run_name='__main__', alter_sys=True)"
)
"""``python -m bench`` with Python's own Ctrl-C handler, as in a terminal: a process started
in the background by a non-interactive shell (``make test-slow &``, ``nohup``) ignores SIGINT,
and its children inherit that, so the Ctrl-C test failed there without this."""


def _sweep_with_hanging_runs(
    tmp_path: Path, methods: list[str], *extra: str
) -> subprocess.Popen[str]:
    argv = [*SWEEP, "--methods", *methods, "--duration", "0.2", "--out", str(tmp_path / "out")]
    argv += list(extra)
    return subprocess.Popen(
        [sys.executable, "-c", DEFAULT_SIGINT, *argv, "--time-limit", "600"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow  # a sweep in a subprocess, killed (3.3 s)
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_kill_9_of_the_sweep_leaves_no_child_behind(tmp_path):
    proc = _sweep_with_hanging_runs(tmp_path, [f"{FAULTY}:Hang"], "--seeds", "2")
    kids: set[int] = set()
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 120), proc.stderr
        kids = _children(proc.pid)
        time.sleep(0.5)  # let the children reach the method's sleep
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        assert _wait_for(lambda: not any(_alive(k) for k in kids), 5), kids
    finally:
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        for k in kids | _children(proc.pid):  # never leave a hanging child to the machine
            with contextlib.suppress(ProcessLookupError):
                os.kill(k, signal.SIGKILL)


def _threads_taking_sigint(pid: int) -> list[int]:
    """The process's threads other than its main one that do not block SIGINT (a signal
    sent to a thread that blocks it goes to another thread, maybe the main one)."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            status = (task / "status").read_text()
            blocked = int(status.split("SigBlk:")[1].split()[0], 16)
            if int(task.name) != pid and not blocked & (1 << (signal.SIGINT - 1)):
                out.append(int(task.name))
    return sorted(out)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("to", ["process", "other threads"])
def test_ctrl_c_keeps_the_finished_runs_and_says_how_to_resume(tmp_path, to):
    """A Ctrl-C is process-directed: the kernel may hand it to any thread that does not
    block it. Sent to the executor's other threads, it must still end the sweep (the main
    thread once waited for the runs in flight without a timeout, which only a signal to the
    main thread itself interrupts: the sweep sat there until the hanging run's 600 s)."""
    proc = _sweep_with_hanging_runs(tmp_path, [f"{FAULTY}:Zero", f"{FAULTY}:Hang"])
    runs = tmp_path / "out" / "runs"
    assert _wait_for(lambda: runs.is_dir() and any(runs.glob("*Zero*.json")), 180)
    kids = _children(proc.pid)
    if to == "process":
        os.kill(proc.pid, signal.SIGINT)
    else:  # kill() of a thread id: the signal goes to that thread when it can take it
        time.sleep(2.0)  # the Zero run recorded: the main thread now waits for the Hang run
        others = _threads_taking_sigint(proc.pid)
        assert others, "the sweep runs its runs from worker threads"
        for tid in others:
            os.kill(tid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=60)
    finally:  # a sweep that did not stop must not outlive the test
        if proc.poll() is None:
            for pid in (*_children(proc.pid), proc.pid):
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, err
    assert "interrupted: rerun the same command to resume" in err and "Traceback" not in err
    assert [p.name for p in runs.glob("*.json")] == [next(runs.glob("*Zero*.json")).name]
    assert len(pd.read_csv(tmp_path / "out" / "results.csv")) == 1
    assert not any(_alive(k) for k in kids)


def test_a_closed_output_pipe_ends_quietly():
    proc = subprocess.Popen(
        [sys.executable, "-m", "bench", "list", "suites"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # as `| head -0` would
    err = proc.stderr.read().decode()
    assert proc.wait(60) == 0 and err == ""


# --- an unstable method ------------------------------------------------------------------


class Unstable(Method):
    """Commands 1e300 rad/s on every joint: physically impossible."""

    def solve(self, stack: Stack) -> Command:
        return Command(np.full(stack.n_arm, 1e300), np.zeros(stack.n_vehicle))


def _world_has_health() -> bool:
    try:
        from scenarios.world import World
    except ImportError:
        return False
    return hasattr(World, "health")


@pytest.mark.xfail(
    not _world_has_health(), reason="needs World.health() (physical plausibility)", strict=False
)
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # 1e300 squared
def test_a_method_commanding_1e300_rad_s_fails_naming_the_plausibility_check():
    from bench.runner import RunSpec, run

    spec = RunSpec.create(
        "smoke", "smoke_paper", f"{Path(__file__).resolve()}:Unstable", duration=0.2
    )
    row = run(spec).row
    assert row["status"] == "failed"
    assert "physically unsound" in row["reason"] or "plausib" in row["reason"]


@pytest.mark.slow
def test_a_lost_dask_scheduler_stops_the_sweep_without_recording_the_runs_in_flight(tmp_path):
    distributed = pytest.importorskip("distributed")
    import threading

    from bench.executors import DaskExecutor, ExecutorError
    from bench.sweep import SweepConfig, run_sweep

    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    )
    executor = DaskExecutor(cluster.scheduler_address, connect_s=10, silence_s=3)
    cfg = SweepConfig(
        suite="smoke", scenarios=("smoke_paper",), methods=(f"{FAULTY}:Hang",), duration=0.2
    )
    threading.Timer(5.0, cluster.close).start()
    with pytest.raises(ExecutorError, match=r"lost the Dask scheduler at .* rerun the same"):
        run_sweep(cfg, tmp_path / "out", executor=executor, progress=False, report=False)
    assert not (tmp_path / "out").exists()  # no failed row for a run that was cancelled
