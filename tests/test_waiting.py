"""The main thread's waits for futures wake, so a Ctrl-C another thread received is raised."""

from __future__ import annotations

import signal
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor

import pytest

from bench.waiting import WAKE_S, completed


class Interrupted(Exception):
    pass


def test_completed_yields_every_future_as_it_completes():
    with ThreadPoolExecutor(2) as pool:
        futs = [pool.submit(time.sleep, d) for d in (0.2, 0.0, 0.1)]
        got = list(completed(futs))
    assert sorted(map(id, got)) == sorted(map(id, futs)) and got[-1] is futs[0]
    assert list(completed([])) == []


@pytest.mark.skipif(not hasattr(signal, "pthread_kill"), reason="needs pthread_kill")
def test_a_signal_delivered_to_another_thread_ends_the_wait():
    """The signal goes to a worker thread (as Linux may choose for a Ctrl-C); the handler
    runs in the main thread only once its wait wakes. A wait without a timeout (as
    ``concurrent.futures.as_completed``) would sit until the future's fallback end at 5 s."""
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers are set from the main thread")

    def handler(signum, frame):
        raise Interrupted

    previous = signal.signal(signal.SIGINT, handler)
    fut: Future[None] = Future()
    started = threading.Event()

    def hit():
        started.wait()
        time.sleep(0.2)  # the main thread is in its wait by now
        signal.pthread_kill(threading.get_ident(), signal.SIGINT)  # to this thread only
        time.sleep(5.0)
        fut.set_result(None)  # the fallback end of the wait

    t = threading.Thread(target=hit, daemon=True)
    t.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(Interrupted):
            started.set()
            for _ in completed([fut]):
                pass
        assert time.monotonic() - t0 < 0.2 + 3 * WAKE_S
    finally:
        signal.signal(signal.SIGINT, previous)
