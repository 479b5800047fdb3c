"""World demo and speed probe: ``python -m scenarios.demo [--duration 60] [--repeat N]``.

Runs a World with a fixed command (a slow arm motion and a gentle vehicle motion; the hand
reaches the sea floor after about 35 s, so contacts are exercised too), with
realistic sensing and every disturbance on, reading the estimate and the truth at every
control tick as the harness does, and prints the real-time factor, the wall time, the
number of steps and the MuJoCo warnings. One BLAS/OpenMP thread (set before numpy loads).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402  (the thread settings must precede numpy)
import time  # noqa: E402

import numpy as np  # noqa: E402

from scenarios.world import VARIANTS, World, WorldConfig  # noqa: E402

QDOT_DEMO = (0.01, -0.005, 0.0, 0.005, 0.0, 0.0, 0.02)
"""Fixed arm command [rad/s]: stays inside the joint limits for well over 60 s."""
V_DEMO = {"4dof": (0.05, 0.02, 0.0, 0.02), "6dof": (0.05, 0.02, 0.0, 0.0, 0.0, 0.02)}
"""Fixed vehicle command [m/s, rad/s] of the actuated components."""


def run_demo(duration: float, variant: str, seed: int = 0) -> dict[str, float]:
    """Run one world for ``duration`` [s]; return timing and end-state figures."""
    world = World(WorldConfig(variant=variant), seed=seed)
    qdot = np.array(QDOT_DEMO)
    v = np.array(V_DEMO[variant])
    n = round(duration / world.arm_dt)
    lost = 0
    t0 = time.perf_counter()
    c0 = time.thread_time()
    for _ in range(n):
        vt = world.is_vehicle_tick()
        est = world.estimate()
        world.truth()
        lost += est.vision != "ok"
        world.step(qdot, v if vt else None)
    wall = time.perf_counter() - t0
    cpu = time.thread_time() - c0
    truth = world.truth()
    return {
        "wall": wall,
        "steps": float(n),
        "substeps": float(n * world.config.substeps),
        "cpu": cpu,
        "rtf": world.time / wall,
        "rtf_cpu": world.time / cpu if cpu > 0 else float("inf"),
        "vision_lost_fraction": lost / max(1, n),
        "distance": float(np.linalg.norm(truth.vehicle_position - world.config.vehicle_start)),
        "warnings": float(sum(world.warnings().values())),
        **{f"warn/{k}": float(c) for k, c in world.warnings().items() if c},
    }


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated time [s]")
    parser.add_argument("--repeat", type=int, default=1, help="number of runs")
    parser.add_argument("--variant", default="4dof", choices=list(VARIANTS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.repeat < 1:
        parser.error("--duration must be > 0 and --repeat >= 1")
    print(
        f"world demo: variant {args.variant}, {args.duration:g} s simulated, sensing and "
        f"disturbances on, estimate + truth read every tick, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}"
    )
    rtfs = []
    for r in range(args.repeat):
        res = run_demo(args.duration, args.variant, seed=args.seed + r)
        rtfs.append(res["rtf"])
        warn = {k[5:]: int(v) for k, v in res.items() if k.startswith("warn/")}
        print(
            f"run {r + 1}: wall {res['wall']:.3f} s (CPU {res['cpu']:.3f} s), real-time factor "
            f"{res['rtf']:.1f} (CPU {res['rtf_cpu']:.1f}), "
            f"{int(res['steps'])} control steps ({int(res['substeps'])} physics steps), "
            f"vehicle moved {res['distance']:.2f} m, vision lost "
            f"{100 * res['vision_lost_fraction']:.0f} % of ticks, "
            f"MuJoCo warnings: {warn or 'none'}"
        )
    if args.repeat > 1:
        print(
            f"real-time factor: median {float(np.median(rtfs)):.1f}, "
            f"min {min(rtfs):.1f}, max {max(rtfs):.1f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
