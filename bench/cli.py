"""Command line: ``python -m bench`` (or the ``ineqbench`` console script).

Verbs::

    list methods|scenarios|suites
    run --suite S [--methods ...] [--scenarios ...] [--seeds N] [--out DIR] [--force]
        [--executor local|dask] [--address ADDR] [--workers N] [--duration T]
        [--config FILE.toml] [--set KEY=VALUE ...]
    render --scenario S --method M [--out FILE.mp4|.gif] [--duration T] [--fps 20]
        [--width 640 --height 480] [--seed K] [--time-limit S] [--no-shadows]
    report DIR
    perf [--methods A,B] [--repeats N] [--json FILE]
    warm [--methods A ...] [--workers N]

Every option is checked before anything is written (types and ranges:
bench/options.py); a bad one gives one line ``error: ...`` and exit code 2. Exit codes:
0 done, 1 done with broken results named or a run-time failure, 2 bad input, 130
interrupted (rerun the same command to resume).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from bench.executors import single_thread_env
from bench.options import OneLineParser, OptionError, check_out_dir, option_type

LIST_KINDS = ("methods", "scenarios", "suites")
EXECUTORS = ("local", "dask")


def _cmd_list(args: argparse.Namespace) -> int:
    if args.what == "methods":
        from bench.registry import list_methods

        rows = list_methods()
        w = max([len(r.name) for r in rows] + [4])
        f = max([len(r.family) for r in rows] + [6])
        print(f"{'name':<{w}}  {'family':<{f}}  {'available':<9}  description")
        for r in rows:
            avail = "yes" if r.available else "no"
            desc = r.description if r.available else f"{r.description} [{r.reason}]"
            print(f"{r.name:<{w}}  {r.family:<{f}}  {avail:<9}  {desc}")
    elif args.what == "scenarios":
        from bench.registry import scenarios

        found = scenarios()
        w = max([len(n) for n in found] + [4])
        print(f"{'name':<{w}}  {'duration':>8}  {'tags':<22}  description")
        for n, s in found.items():
            print(f"{n:<{w}}  {s.duration:>7.0f}s  {','.join(s.tags):<22}  {s.description}")
    else:
        from bench.estimate import human, sweep_seconds
        from bench.registry import suites
        from bench.sweep import SweepConfig, SweepError, plan, suite_methods, suite_scenarios

        found_suites = suites()
        w = max([len(n) for n in found_suites] + [5])
        print(f"{'suite':<{w}} {'seeds':>5} {'runs':>5}  {'time, 2 workers':<16} description")
        for n, su in found_suites.items():
            scen = suite_scenarios(su)
            meth = suite_methods(su)
            try:
                specs = plan(SweepConfig(suite=n))
                est = human(sweep_seconds(specs, workers=2))
            except SweepError as exc:
                specs, est = [], f"(cannot plan: {exc})"
            print(
                f"{n:<{w}} {su.seeds:>5} {len(specs):>5}  {est:<16} {su.description}: "
                f"{', '.join(scen)} x {len(meth)} methods"
            )
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from bench.executors import DaskExecutor, LocalExecutor
    from bench.sweep import SweepConfig, run_sweep

    if args.executor == "dask":
        if not args.address:
            raise UsageError("--executor dask needs --address (e.g. tcp://127.0.0.1:8786)")
        executor: DaskExecutor | LocalExecutor = DaskExecutor(args.address)
    else:
        executor = LocalExecutor(args.workers)
    if args.config or args.set:
        from bench.config import config_from_dict, load_config_args

        raw, source = load_config_args(args.config, _run_flags(args), args.set or ())
        cfg = config_from_dict(raw, source)
    elif not args.suite:
        raise UsageError("run needs --suite or --config FILE")
    else:
        cfg = SweepConfig(
            suite=args.suite,
            scenarios=tuple(args.scenarios or ()),
            methods=tuple(args.methods or ()),
            seeds=args.seeds,
            duration=args.duration,
            time_limit=600.0 if args.time_limit is None else args.time_limit,
        )
    out = args.out or os.path.join("out", cfg.suite)
    summary = run_sweep(
        cfg,
        out,
        executor=executor,
        force=args.force,
        progress=not args.no_progress,
        report=not args.no_report,
    )
    print(
        f"{summary['ran']} run(s) done ({summary['failed']} failed), {summary['skipped']} "
        f"skipped as already finished; results in {summary['out']} "
        f"(report: {os.path.join(summary['out'], 'report.md')})"
    )
    return 0


def _run_flags(args: argparse.Namespace) -> dict[str, object]:
    """The selection flags of ``run`` that were given (they override a config file)."""
    flags = {
        "suite": args.suite,
        "scenarios": args.scenarios,
        "methods": args.methods,
        "seeds": args.seeds,
        "duration": args.duration,
        "time_limit": args.time_limit,
    }
    return {k: v for k, v in flags.items() if v is not None}


def _cmd_render(args: argparse.Namespace) -> int:
    from bench.render import render_video

    info = render_video(
        args.scenario,
        args.method,
        args.out,
        duration=args.duration,
        fps=args.fps,
        width=args.width,
        height=args.height,
        seed=args.seed,
        progress=not args.no_progress,
        shadows=not args.no_shadows,
        time_limit=args.time_limit,
    )
    print(
        f"wrote {info['out']}: {info['frames']} frames at {info['fps']:g} fps "
        f"({info['width']}x{info['height']} px), run status {info['status']}, "
        f"{info['wall_s']:.1f} s wall ({info['frames_per_wall_s']:.1f} frames/s)"
    )
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from bench.integrity import check_folder
    from bench.report import write_report

    root = Path(args.dir)
    if not root.is_dir():
        raise UsageError(f"{args.dir!r} is not a folder")
    found = check_folder(root)
    if found.shape:
        raise UsageError(f"{args.dir!r} cannot hold a report: {found.shape[0]}")
    if not (root / "runs").is_dir():
        raise UsageError(f"{args.dir!r} is not a results folder (no runs/ inside)")
    check_out_dir(root, "report")
    for note in found.notes:
        print(f"warning: {note}; the report's metadata is left blank", file=sys.stderr)
    broken = found.broken()
    for line in broken:
        print(f"warning: {line}; left out (rerun the sweep to redo it)", file=sys.stderr)
    if found.traceless():
        print(
            f"note: {len(found.traceless())} run(s) have no trace: their rows are reported, "
            "their figures are the ones drawn before (if any)",
            file=sys.stderr,
        )
    path = write_report(root, figures=args.figures)
    print(f"wrote {path}")
    if broken:
        print(
            f"error: {len(broken)} broken run file(s) or trace(s) (listed above); "
            "rerun the same sweep command to redo them",
            file=sys.stderr,
        )
        return 1
    return 0


def _cmd_perf(args: argparse.Namespace) -> int:
    from bench import perf

    perf.main(args.rest)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="python -m bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="verb", required=True)
    pl = sub.add_parser("list", help="list methods, scenarios or suites")
    pl.add_argument("what", choices=LIST_KINDS)
    pl.set_defaults(func=_cmd_list)
    pr = sub.add_parser("run", help="run a sweep")
    pr.add_argument("--suite", help="suite name (or `suite = ...` in --config)")
    pr.add_argument("--config", metavar="FILE", help="TOML configuration file (bench/config.py)")
    pr.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a configuration key, e.g. world.current.mean_speed=0.3 (repeatable)",
    )
    pr.add_argument("--methods", nargs="+")
    pr.add_argument("--scenarios", nargs="+")
    pr.add_argument("--seeds", type=option_type("seeds"), help="seeds per run, in [1, 1000]")
    pr.add_argument("--out")
    pr.add_argument(
        "--force",
        action="store_true",
        help="redo finished runs of the selection (refused if it would leave runs of "
        "another configuration in the folder)",
    )
    pr.add_argument("--executor", choices=EXECUTORS, default="local")
    pr.add_argument("--address", help="Dask scheduler address for --executor dask")
    pr.add_argument(
        "--workers", type=option_type("workers"), default=2, help="local worker processes (2)"
    )
    pr.add_argument(
        "--duration",
        type=option_type("duration"),
        help="override every scenario's duration [s], in (0, 3600]",
    )
    pr.add_argument(
        "--time-limit",
        type=option_type("time_limit"),
        help="per-run wall limit [s], in (0, 86400] (600)",
    )
    pr.add_argument("--no-progress", action="store_true")
    pr.add_argument(
        "--no-report",
        action="store_true",
        help="write the tables but not report.md and figures (make bench reports once at the end)",
    )
    pr.set_defaults(func=_cmd_run)
    _add_render(sub.add_parser("render", help="video of one closed-loop run (MP4 or GIF)"))
    prep = sub.add_parser("report", help="regenerate report and figures from saved results")
    prep.add_argument("dir")
    prep.add_argument(
        "--figures",
        choices=("paper", "all"),
        default="paper",
        help="figures 6-8 for the paper's methods only (paper) or every (scenario, method)",
    )
    prep.set_defaults(func=_cmd_report)
    pp = sub.add_parser(
        "perf", help="speed figures: method solve times, stack build, world, harness"
    )
    pp.add_argument("rest", nargs=argparse.REMAINDER)
    pp.set_defaults(func=_cmd_perf)
    pw = sub.add_parser(
        "warm", help="compile the methods' numba kernels into the cache, in parallel processes"
    )
    pw.add_argument("rest", nargs=argparse.REMAINDER)
    return p


def _add_render(pv: argparse.ArgumentParser) -> None:
    pv.add_argument("--scenario", required=True)
    pv.add_argument("--method", required=True)
    pv.add_argument("--out", help="output .mp4 or .gif (default out/<scenario>__<method>.mp4)")
    pv.add_argument(
        "--duration", type=option_type("duration"), help="simulated time [s] (the scenario's)"
    )
    pv.add_argument(
        "--fps", type=option_type("render.fps"), default=20.0, help="frames per simulated s (20)"
    )
    pv.add_argument(
        "--width", type=option_type("render.width"), default=640, help="frame width [px] (640)"
    )
    pv.add_argument(
        "--height", type=option_type("render.height"), default=480, help="frame height [px] (480)"
    )
    pv.add_argument("--seed", type=option_type("render.seed"), default=0)
    pv.add_argument(
        "--time-limit",
        type=option_type("time_limit"),
        default=3600.0,
        help="wall-clock limit of the render [s] (3600)",
    )
    pv.add_argument(
        "--no-shadows", action="store_true", help="no shadows: about 2.3x faster rendering"
    )
    pv.add_argument("--no-progress", action="store_true")
    pv.set_defaults(func=_cmd_render)


class UsageError(ValueError):
    """A command that cannot be carried out as given (exit code 2)."""


def _user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that are the user's input, printed as one line with exit code 2."""
    from bench.config import ConfigError
    from bench.executors import ExecutorError
    from bench.lock import LockError
    from bench.overrides import OverrideError
    from bench.params import ParamError
    from bench.registry import UnknownMethodError, UnknownNameError
    from bench.render import RenderError
    from bench.results import ResultsError
    from bench.sweep import SweepError

    return (
        UsageError,
        OptionError,
        ConfigError,
        SweepError,
        ResultsError,
        LockError,
        ExecutorError,
        RenderError,
        UnknownMethodError,
        UnknownNameError,
        ParamError,
        OverrideError,
    )


def one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _dispatch(argv: list[str]) -> int:
    if argv[:1] == ["perf"]:  # its options belong to bench.perf's own parser
        from bench import perf

        perf.main(argv[1:])
        return 0
    if argv[:1] == ["warm"]:  # likewise bench.warm's
        from bench import warm

        return warm.main(argv[1:])
    args = build_parser().parse_args(argv)
    return int(args.func(args))


def _quiet_stdout() -> None:
    """After a broken pipe: send what is left of stdout nowhere (no error at exit)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (tests): nothing is flushed at exit
        sys.stdout = open(os.devnull, "w")


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; returns its exit code.

    Exit codes: 0 done; 1 done with broken results named (``report``), a run-time
    failure (a lost Dask scheduler) or an internal error; 2 bad input (one line naming the
    option and its valid range or names; nothing written); 130 interrupted (Ctrl-C:
    finished runs are kept; rerun the same command to resume). A closed output pipe
    (``list suites | head -2``) ends quietly.
    """
    single_thread_env()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        try:
            code = _dispatch(argv)
            sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
            return code
        except _user_errors() as exc:
            print(f"error: {one_line(exc)}", file=sys.stderr)
            return 2
    except KeyboardInterrupt:
        print("\ninterrupted: rerun the same command to resume", file=sys.stderr)
        return 130
    except BrokenPipeError:
        _quiet_stdout()
        return 0
    except Exception as exc:  # a bug: one line, the traceback on request
        if os.environ.get("INEQBENCH_TRACEBACK"):
            raise
        print(
            f"error: internal error: {type(exc).__name__}: {one_line(exc)} (a bug: rerun with "
            "INEQBENCH_TRACEBACK=1 for the traceback and report it)",
            file=sys.stderr,
        )
        return 1
