"""Deliberately faulty methods for the harness's fault-isolation tests.

Each one behaves like a trivial method (zero command) until its fault triggers.
"""

from __future__ import annotations

import os
import time

import numpy as np

from bench.contract import Command, Method, Stack


class _Counting(Method):
    family = "test fault"
    description = "test method"

    def __init__(self, step: int = 3) -> None:
        self.step = int(step)
        self.k = 0

    def fault(self, stack: Stack) -> Command:
        raise NotImplementedError

    def solve(self, stack: Stack) -> Command:
        self.k += 1
        if self.k > self.step:
            return self.fault(stack)
        return Command(qdot=np.zeros(stack.n_arm), v=np.zeros(stack.n_vehicle))


class RaiseAtStep(_Counting):
    def fault(self, stack: Stack) -> Command:
        raise RuntimeError(f"deliberate failure at step {self.k - 1}")


class ReturnNaN(_Counting):
    def fault(self, stack: Stack) -> Command:
        return Command(qdot=np.full(stack.n_arm, np.nan), v=np.zeros(stack.n_vehicle))


class Hang(_Counting):
    def fault(self, stack: Stack) -> Command:
        time.sleep(3600)
        raise AssertionError("unreachable")


class KillWorker(_Counting):
    def fault(self, stack: Stack) -> Command:
        os._exit(7)


class Zero(_Counting):
    """Never faults: always a zero command."""

    def __init__(self, step: int = 10**9) -> None:
        super().__init__(step)
