"""Reproducibility of the methods: two fresh instances give bit-identical commands.

A closed-loop benchmark amplifies rounding-level differences (the README's robustness
paragraph), so a method whose answer depends on anything but the Stack sequence makes its
own results irreproducible. Every registered method is checked on the same sequence of
synthetic stacks, except the proxsuite back-ends: proxsuite's results depend on where its
buffers land in memory (about 1e-16 between solver objects on identical arrays, measured;
README, Known limitations), which this test would report at random. ``hqp_daqp`` and
``weighted_qp`` fall back to proxsuite when DAQP fails numerically (``fallback_proxsuite``
in the diagnostics); on this sequence DAQP never fails, which the test checks too (a tick
that falls back is not reproducible either).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.registry import available_names, make_method
from bench.testing import paper_like_specs, random_stack

NOT_REPRODUCIBLE = frozenset(
    {
        "cascade_qp.proxsuite",
        "cascade_qp",
        "cascade_qp.proxsuite.damped",
        "cascade_qp.proxsuite.unverified",
    }
)
"""Registry names whose solver is not bitwise reproducible (proxsuite)."""

SLOW = frozenset({"cascade_qp.cvxpy", "cascade_qp.osqp"})
"""Checked by ``make test-slow`` only: 80 certified cascade solves take 10 s and more here.
The readable ``.numpy`` back-ends (up to 5.6 s each) are checked there too; their numba
kernels stay in the default suite."""


def _slow(name: str) -> bool:
    return name in SLOW or name.endswith(".numpy")


def _sequence(n: int = 40):
    rng = np.random.default_rng(17)
    return [random_stack(rng, paper_like_specs()) for _ in range(n)]


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.slow) if _slow(n) else n
        for n in available_names()
        if n not in NOT_REPRODUCIBLE
    ],
)
def test_two_fresh_instances_give_identical_commands(name: str) -> None:
    stacks = _sequence()
    out = []
    for _ in range(2):
        m = make_method(name)
        m.setup(stacks[0])
        out.append([m.solve(s) for s in stacks])
    for k, (a, b) in enumerate(zip(*out, strict=True)):
        assert a.ok == b.ok, (k, a.reason, b.reason)
        np.testing.assert_array_equal(a.qdot, b.qdot, err_msg=f"tick {k}")
        np.testing.assert_array_equal(a.v, b.v, err_msg=f"tick {k}")
        assert a.diagnostics.get("fallback_proxsuite", 0.0) == 0.0, f"tick {k}"
