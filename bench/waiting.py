"""Waiting for futures from the main thread in a way a Ctrl-C always interrupts.

A Ctrl-C (SIGINT) is sent to the process, and Linux hands it to any thread that does not
block it: often a worker or pool-management thread sitting in a pipe's ``poll``. Python runs
its handler (``KeyboardInterrupt``) only in the main thread, and a main thread blocked in a
wait without a timeout (a lock acquire) is woken only by a signal delivered to itself, so a
sweep once sat after a Ctrl-C until its hanging run's time limit (600 s). Every wait of the
main thread therefore wakes at least every :data:`WAKE_S` seconds, which lets the pending
``KeyboardInterrupt`` be raised (tests/test_integrity.py sends the Ctrl-C to the other
threads).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from typing import Any, TypeVar, cast

WAKE_S = 0.5
"""The longest the main thread waits for futures without waking [s]."""

F = TypeVar("F", bound="Future[Any]")


def completed(futures: Iterable[F]) -> Iterator[F]:
    """Yield ``futures`` as they complete (as ``concurrent.futures.as_completed``), waking
    every :data:`WAKE_S` seconds so that a Ctrl-C delivered to another thread is raised."""
    pending: set[Future[Any]] = set(futures)
    while pending:
        done, pending = wait(pending, timeout=WAKE_S, return_when=FIRST_COMPLETED)
        yield from cast("set[F]", done)
