"""Executors: run many RunSpecs, isolated, on a local pool or a Dask cluster.

Isolation: every run executes in a forked child process pinned to one core with one BLAS
thread. The parent waits for the child's answer up to the run's time limit; a child that
hangs is killed (status ``timeout``), one that dies (segfault, ``os._exit``, OOM kill) gives
status ``failed`` with its exit code, and a method exception inside the run is already a
``failed`` row produced by the runner. In every case the sweep goes on.

- :class:`LocalExecutor`: a pool of ``workers`` slots (default 2, one per core of the
  benchmark machine); slot i pins its children to core ``i % cpu_count``.
- :class:`DaskExecutor`: submits the same isolated run function to a Dask distributed
  scheduler (``--executor dask --address tcp://host:8786``). Results come back to the client,
  which writes them, so workers need no shared file system. :meth:`DaskExecutor.check`
  connects before anything is written (an unreachable address fails in
  :data:`DASK_CONNECT_S`); a scheduler that stops answering for :data:`DASK_SILENCE_S`
  during the sweep ends it with :class:`ExecutorError` (finished runs are kept).

Children die with their parent: each forked child asks the kernel for SIGKILL when the
thread that forked it dies (``prctl(PR_SET_PDEATHSIG)`` on Linux; elsewhere a watchdog
thread polls ``os.getppid()``), closes the read end of its own pipe, and runs in its own
process group (Ctrl-C reaches the parent only, which kills the children it waits for).
So ``kill -9`` of the sweep leaves no child blocked on a pipe nobody reads.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import importlib.util
import multiprocessing as mp
import os
import queue
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, ThreadPoolExecutor, wait
from typing import Any

from bench.runner import RunSpec
from bench.waiting import WAKE_S

Outcome = tuple[dict[str, Any], bytes | None]
"""A run's results row and its trace as Parquet bytes (None when the run produced none)."""

DASK_CONNECT_S = 10.0
"""Seconds to reach the Dask scheduler before the sweep is refused."""
DASK_SILENCE_S = 30.0
"""Seconds without a connection to the Dask scheduler after which the sweep stops."""
PR_SET_PDEATHSIG = 1


class ExecutorError(RuntimeError):
    """The executor cannot run the sweep (an unreachable or lost Dask scheduler)."""


THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def single_thread_env() -> None:
    """Set one BLAS/OpenMP thread for this process and its children."""
    for k in THREAD_ENV:
        os.environ[k] = "1"
    if importlib.util.find_spec("threadpoolctl") is None:
        return  # optional: the variables above suffice for libraries loaded after this
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


_PREWARMED: set[type] = set()


def prewarm(specs: Iterable[RunSpec]) -> None:
    """Let each kind of scenario load its compiled code once, before runs are forked.

    A resolved scenario may offer ``prewarm()`` (the UVMS scenarios load their compiled
    objective kernel: about 0.3 s that every forked child would otherwise pay again).
    When it fails, a RuntimeWarning says why and every run loads the code itself, so a
    run that needs it reports the error and the sweep goes on.
    """
    for spec in specs:
        kind = type(spec.scenario)
        hook = getattr(spec.scenario, "prewarm", None)
        if kind in _PREWARMED or hook is None:
            continue
        _PREWARMED.add(kind)
        try:
            hook()
        except Exception as exc:  # reported; the runs load it themselves
            warnings.warn(
                f"prewarming {kind.__name__} before forking failed ({exc!r}); every run "
                "loads its compiled code itself and reports any error",
                RuntimeWarning,
                stacklevel=2,
            )


def failed_row(spec: RunSpec, status: str, reason: str) -> dict[str, Any]:
    """A results row for a run that produced no row of its own."""
    return {
        **spec.key(),
        "status": status,
        "reason": reason,
        "success": False,
    }


def _execute(spec: RunSpec) -> Outcome:
    """Run in this process and serialize (never raises)."""
    from bench.results import trace_to_bytes
    from bench.runner import run

    try:
        res = run(spec)
    except Exception as exc:
        tb = traceback.format_exc(limit=4).strip().splitlines()
        return failed_row(spec, "failed", f"{type(exc).__name__}: {exc} [{tb[-1]}]"), None
    return res.row, trace_to_bytes(res.trace)


def die_with_parent(parent: int) -> None:
    """Make this (forked) process die when ``parent`` does (see the module docstring)."""
    libc_name = ctypes.util.find_library("c") if sys.platform.startswith("linux") else None
    if libc_name:
        libc = ctypes.CDLL(libc_name, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            if os.getppid() != parent:  # the parent died before the request took effect
                os._exit(1)
            return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _child(spec: RunSpec, conn: Any, core: int | None, parent: int, other_end: Any) -> None:
    die_with_parent(parent)
    other_end.close()  # only the parent reads: a dead parent means EPIPE, never a block
    os.setpgid(0, 0)  # Ctrl-C goes to the parent, which ends the children itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    single_thread_env()
    pinned: int | None = None
    if core is not None and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {core})
            pinned = core
        except OSError:  # not allowed here (a container's CPU set): the row says unpinned
            pinned = None
    out = _execute(spec)
    out[0]["pinned_core"] = pinned
    conn.send(out)
    conn.close()


_LIVE: set[Any] = set()
"""Children currently running (killed by :func:`kill_children` on an interrupt)."""
_LIVE_LOCK = threading.Lock()


def kill_children() -> None:
    """Kill every child this process is waiting for (an interrupted sweep)."""
    with _LIVE_LOCK:
        procs = list(_LIVE)
    for proc in procs:
        if proc.is_alive():
            proc.kill()


def run_isolated(spec: RunSpec, core: int | None = None) -> Outcome:
    """Run ``spec`` in a forked, pinned child; enforce ``spec.time_limit``.

    Falls back to running in-process where children cannot be started (a daemonic worker
    process); the time limit is then not enforced.
    """
    if mp.current_process().daemon or "fork" not in mp.get_all_start_methods():
        row, data = _execute(spec)
        row["isolated"] = False
        return row, data
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(spec, send, core, os.getpid(), recv), daemon=False)
    t0 = time.monotonic()
    proc.start()
    with _LIVE_LOCK:
        _LIVE.add(proc)
    send.close()
    out: Outcome | None = None
    try:
        if recv.poll(spec.time_limit):
            try:
                out = recv.recv()
            except EOFError:
                out = None
        if out is None:
            proc.join(1.0)  # a worker that died closes its pipe before it is reaped
            if proc.is_alive():
                proc.kill()
                proc.join(5)
                return failed_row(
                    spec, "timeout", f"no result within the time limit of {spec.time_limit:g} s"
                ), None
            proc.join(5)
            return failed_row(
                spec, "failed", f"worker process died with exit code {proc.exitcode}"
            ), None
        proc.join(10)
        if proc.is_alive():
            proc.kill()
        out[0]["isolated"] = True
        out[0]["run_wall_s"] = time.monotonic() - t0
        return out
    except BaseException:
        if proc.is_alive():
            proc.kill()
        raise
    finally:
        with _LIVE_LOCK:
            _LIVE.discard(proc)
        recv.close()


class LocalExecutor:
    """A local pool of ``workers`` isolated slots (default 2)."""

    name = "local"

    def __init__(self, workers: int = 2) -> None:
        from bench.options import check

        self.workers = check("workers", workers)

    def describe(self) -> str:
        return (
            f"local pool of {self.workers} worker process(es), one BLAS thread each, "
            "pinned one per core"
        )

    def check(self) -> None:
        """Nothing to reach for a local pool (see :meth:`DaskExecutor.check`)."""

    def map(self, specs: Iterable[RunSpec]) -> Iterator[tuple[RunSpec, Outcome]]:
        """Yield (spec, outcome) as runs finish.

        When the caller stops early (an interrupt, an error, ``close()``), the children
        still running are killed and their runs are not yielded.
        """
        specs = list(specs)
        prewarm(specs)
        ncpu = os.cpu_count() or 1
        cores: queue.Queue[int] = queue.Queue()
        for i in range(self.workers):
            cores.put(i % ncpu)

        def task(spec: RunSpec) -> Outcome:
            core = cores.get()
            try:
                return run_isolated(spec, core)
            finally:
                cores.put(core)

        pool = ThreadPoolExecutor(max_workers=self.workers)
        futs: dict[Future[Outcome], RunSpec] = {}
        try:
            it = iter(specs)
            for spec in it:
                futs[pool.submit(task, spec)] = spec
                if len(futs) >= self.workers:
                    break
            while futs:
                # with a timeout: a Ctrl-C handed to another thread is raised (bench.waiting)
                done, _ = wait(futs, timeout=WAKE_S, return_when=FIRST_COMPLETED)
                for f in done:
                    spec = futs.pop(f)
                    yield spec, f.result()
                    nxt = next(it, None)
                    if nxt is not None:
                        futs[pool.submit(task, nxt)] = nxt
        finally:
            if futs:  # stopped early: end the runs in flight, do not wait for them
                pool.shutdown(wait=False, cancel_futures=True)
                end = time.monotonic() + 10.0  # a run still forking its child is killed too
                while time.monotonic() < end:
                    kill_children()
                    if all(f.done() for f in futs):
                        break
                    time.sleep(0.05)
            pool.shutdown(wait=True)


def _dask_task(spec: RunSpec) -> Outcome:
    single_thread_env()
    prewarm([spec])  # once per Dask worker process and kind of scenario
    return run_isolated(spec, None)


class DaskExecutor:
    """Runs the sweep on a Dask distributed cluster at ``address``.

    Args:
        address: the scheduler's address (``tcp://host:8786``).
        connect_s: seconds to reach it (:meth:`check`).
        silence_s: seconds without a connection after which a sweep stops.
    """

    name = "dask"

    def __init__(
        self, address: str, connect_s: float = DASK_CONNECT_S, silence_s: float = DASK_SILENCE_S
    ) -> None:
        if importlib.util.find_spec("distributed") is None:
            raise ExecutorError(
                "the dask executor needs the 'dask' extra: pip install 'ineqbench[dask]'"
            )
        if not isinstance(address, str) or not address.strip():
            raise ExecutorError("--address must be a Dask scheduler address (tcp://host:8786)")
        self.address = address.strip()
        self.connect_s = connect_s
        self.silence_s = silence_s
        self._client: Any = None

    def describe(self) -> str:
        return f"Dask distributed cluster at {self.address}"

    def check(self) -> None:
        """Connect to the scheduler (before anything is written).

        Raises:
            ExecutorError: the address is malformed or nothing answers in ``connect_s``.
        """
        if self._client is not None:
            return
        from distributed import Client

        try:
            self._client = Client(self.address, timeout=f"{self.connect_s}s")
        except Exception as exc:  # OSError, TimeoutError, ValueError (bad address), ...
            text = " ".join(str(exc).split())[:160]
            raise ExecutorError(
                f"cannot reach the Dask scheduler at {self.address!r} within "
                f"{self.connect_s:g} s ({type(exc).__name__}: {text}); start one "
                "(dask scheduler) or check --address"
            ) from None

    def _lost(self, exc: BaseException | None) -> ExecutorError:
        why = (
            f"{type(exc).__name__}"
            if exc is not None
            else f"no connection for {self.silence_s:g} s"
        )
        return ExecutorError(
            f"lost the Dask scheduler at {self.address!r} ({why}); finished runs are saved: "
            "rerun the same command to resume"
        )

    def map(self, specs: Iterable[RunSpec]) -> Iterator[tuple[RunSpec, Outcome]]:
        """Yield (spec, outcome) as runs finish; ExecutorError if the scheduler is lost.

        A run cancelled because the connection was lost yields no row (it is not the
        run's failure): the sweep stops and a rerun resumes it.
        """
        from distributed import as_completed

        specs = list(specs)
        self.check()
        client = self._client
        try:
            futs = {client.submit(_dask_task, s, pure=False): s for s in specs}
            done = as_completed(list(futs))
            lost_since: float | None = None
            while not done.is_empty():
                if not done.has_ready():
                    if client.status == "running":
                        lost_since = None
                    elif lost_since is None:
                        lost_since = time.monotonic()
                    elif time.monotonic() - lost_since > self.silence_s:
                        raise self._lost(None)
                    time.sleep(0.1)
                    continue
                for fut in done.next_batch(block=False):
                    spec = futs[fut]
                    try:
                        out = fut.result()
                    except Exception as exc:  # worker lost, KilledWorker, cancelled, ...
                        if isinstance(exc, CancelledError) or client.status != "running":
                            raise self._lost(exc) from None  # not the run's fault: no row
                        out = failed_row(spec, "failed", f"dask: {type(exc).__name__}: {exc}"), None
                    yield spec, out
        finally:
            client.close()
            self._client = None
