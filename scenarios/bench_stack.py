"""Speed of building the full Stack from an Estimate: ``python -m scenarios.bench_stack``.

Times :meth:`scenarios.priorities.StackBuilder.build` (kinematics, every objective of the
default orderings, Level and Stack construction including ``Stack.check``) over a few
thousand perturbed paper start states, and prints the median and p99 [us] for each variant
and each construction path: the default (compiled objectives, template reuse), the
Python reference objectives, and the fully validating constructors. The target (issue:
at most 100 us median) applies to the default path; ``python -m bench perf --sections
stack`` measures the same build along a closed-loop paper run, where the world and the
method run between builds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from scenarios.priorities import StackBuilder
from scenarios.robot import RobotKinematics
from scenarios.state import Estimate


def paper_start_estimate(t: float = 0.0, rng: np.random.Generator | None = None) -> Estimate:
    """The paper's start state (section 6), optionally perturbed by ``rng``.

    Vehicle at [2.15, 1, 3] m, level, yaw 0; arm q = [0, 1.26, 0, -1.25, 0, 0.09, 0];
    object at [2.5, 2, 4.75] m with the world's orientation, i.e. at world minus vehicle
    in the vehicle frame.
    """
    q = np.array([0.0, 1.26, 0.0, -1.25, 0.0, 0.09, 0.0])
    obj = np.array([2.5, 2.0, 4.75]) - np.array([2.15, 1.0, 3.0])
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    if rng is not None:
        q = q + rng.uniform(-0.3, 0.3, 7)
        obj = obj + rng.uniform(-0.2, 0.2, 3)
        quat = quat + np.r_[0.0, rng.uniform(-0.05, 0.05, 3)]
        quat /= np.linalg.norm(quat)
    return Estimate(
        time=t,
        q=q,
        vehicle_position=np.array([2.15, 1.0, 3.0]),
        vehicle_quat=quat,
        v=np.zeros(6),
        object_position=obj,
        object_rotation=np.eye(3),
    )


def time_builds(builder: StackBuilder, estimates: list[Estimate]) -> np.ndarray:
    """Wall time of each build [us]."""
    nv = builder.robot.n_vehicle
    v_held = np.zeros(nv)
    out = np.empty(len(estimates))
    clock = time.perf_counter
    for k, est in enumerate(estimates):
        t0 = clock()
        builder.build(est, dt=0.01, vehicle_tick=k % 10 == 0, v_held=v_held, time=est.time)
        out[k] = clock() - t0
    return out * 1e6


def main(argv: list[str] | None = None) -> None:
    """Print median and p99 build times for both variants and every construction path."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("-n", type=int, default=3000, help="number of builds per case")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    for variant in ("4dof", "6dof"):
        for backend, fast in (("compiled", True), ("python", True), ("python", False)):
            builder = StackBuilder(RobotKinematics(variant), fast=fast, backend=backend)
            ests = [paper_start_estimate(0.01 * k, rng) for k in range(args.n)]
            time_builds(builder, ests[:200])  # warm-up
            t = time_builds(builder, ests)
            stack = builder.build(
                ests[0],
                dt=0.01,
                vehicle_tick=True,
                v_held=np.zeros(builder.robot.n_vehicle),
                time=0.0,
            )
            rows = sum(lv.m for lv in stack.levels)
            print(
                f"{variant} {backend:8} fast={fast!s:5}: {len(stack.levels)} levels, {rows} rows, "
                f"{len(stack.objectives())} objectives | build median {np.median(t):6.1f} us, "
                f"p99 {np.percentile(t, 99):6.1f} us, max {t.max():7.1f} us (n={args.n})"
            )


if __name__ == "__main__":
    main()
