"""The timed window of a solve holds the solve, not the clocks that time it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from bench import runner
from bench.contract import Command, Method, Stack
from bench.testing import LevelSpec, random_stack


class _Zero(Method):
    def solve(self, stack: Stack) -> Command:
        return Command(qdot=np.zeros(stack.n_arm), v=np.zeros(stack.n_vehicle))


def test_the_cpu_clock_is_read_outside_the_wall_window(monkeypatch: pytest.MonkeyPatch) -> None:
    real = time.thread_time_ns

    def slow_cpu_clock() -> int:  # a CPU-clock reading that costs 2 ms of wall time
        end = time.perf_counter_ns() + 2_000_000
        while time.perf_counter_ns() < end:
            pass
        return real()

    monkeypatch.setattr(runner.time, "thread_time_ns", slow_cpu_clock)
    stack = random_stack(np.random.default_rng(0), [LevelSpec(2)])
    cmd, wall_ns, cpu_ns = runner._timed_solve(_Zero(), stack)
    assert cmd.ok
    assert wall_ns < 1_000_000  # the 2 ms readings are outside the wall window
    assert cpu_ns >= 1_000_000  # and the CPU window holds them: it brackets the wall one


def test_a_raising_solve_still_reads_both_clocks(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    real_cpu, real_wall = time.thread_time_ns, time.perf_counter_ns
    monkeypatch.setattr(runner.time, "thread_time_ns", lambda: calls.append("cpu") or real_cpu())
    monkeypatch.setattr(runner.time, "perf_counter_ns", lambda: calls.append("wall") or real_wall())

    class _Boom(_Zero):
        def solve(self, stack: Stack) -> Command:
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        runner._timed_solve(_Boom(), random_stack(np.random.default_rng(0), [LevelSpec(2)]))
    assert calls == ["cpu", "wall", "wall", "cpu"]
