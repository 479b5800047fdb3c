"""A sweep: select (scenario, method, seed) runs, validate up front, execute, collect.

Validation happens before anything runs: unknown suite, scenario or method names, an empty
selection, duplicate methods, unavailable methods or ones whose constructor fails, values
outside their ranges (:mod:`bench.options`), scenario parameters outside their ranges, an
output folder that cannot be written, an unreachable executor and a results folder holding
a different configuration all raise :class:`SweepError` (or the executor's or the lock's
error) with the valid options, and nothing is written.

A sweep holds the folder's lock (:mod:`bench.lock`) while it runs. ``sweep.json``, the
tables and ``meta.json`` are written once the first run has finished (or when every run
was already finished), so a sweep that fails or is interrupted before that leaves the
folder as it was (a folder it created is removed again).

Each run's settings hash covers its settings (:meth:`bench.runner.RunSpec.settings`) and
the hash of its method's source (:func:`method_source_hash`: its file and the method files
it imports), so editing a method's file, its kernel or a helper it imports reruns its runs on
resume instead of skipping them as finished.
"""

from __future__ import annotations

import importlib.util
import shutil
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench import registry
from bench.estimate import human, sweep_seconds
from bench.executors import LocalExecutor
from bench.lock import FolderLock
from bench.options import OptionError, check_out_dir
from bench.options import check as check_option
from bench.overrides import to_plain
from bench.params import ParamError
from bench.registry import MethodSpec, UnknownMethodError
from bench.results import ResultsDir, ResultsError, settings_hash, write_meta
from bench.runner import RunSpec, slug
from bench.scenario import Suite
from bench.source_hash import source_files, source_hash


class SweepError(ValueError):
    """Bad sweep configuration (reported before anything runs)."""


@dataclass(frozen=True)
class SweepConfig:
    """A sweep's selection and settings.

    Attributes:
        suite: suite name.
        scenarios: scenario names (empty: the suite's).
        methods: method names or specs (empty: the suite's, or every available method).
        seeds: number of seeds (None: the suite's default); seeds are 0..seeds-1.
        method_params: per-method keyword parameters ``{method: {param: value}}``.
        world: world overrides applied to every scenario.
        objectives: objective-parameter overrides applied to every scenario.
        priorities: priority orderings ``{"centralized"|"arm"|"vehicle": [level, ...]}``
            replacing the scenarios' (see ``scenarios.priorities.Priorities.from_config``).
        duration: override of every scenario's duration [s].
        time_limit: wall-clock limit per run [s].
        fidelity_every: priority-fidelity sampling period [vehicle ticks], 0 = off.
    """

    suite: str
    scenarios: tuple[str, ...] = ()
    methods: tuple[str, ...] = ()
    seeds: int | None = None
    method_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    world: Mapping[str, Any] = field(default_factory=dict)
    objectives: Mapping[str, Any] = field(default_factory=dict)
    priorities: Mapping[str, Any] = field(default_factory=dict)
    duration: float | None = None
    time_limit: float = 600.0
    fidelity_every: int = 10


def suite_scenarios(suite: Suite) -> tuple[str, ...]:
    """The scenarios a suite selects (by tag), in registration order."""
    return tuple(registry.scenarios(suite.scenario_tag))


def suite_methods(suite: Suite) -> tuple[str, ...]:
    """The methods and variants a suite selects (by tag; every available one without)."""
    return tuple(registry.method_names(suite.method_tag))


def _resolve_methods(cfg: SweepConfig, names: tuple[str, ...]) -> list[MethodSpec]:
    dupes = sorted({m for m in names if names.count(m) > 1})
    if dupes:
        raise SweepError(f"method {dupes[0]!r} is selected twice; name each method once")
    out = []
    for m in names:
        try:
            ms = registry.resolve_method(m, cfg.method_params.get(m, {}))
            if ms.cls().PARAMS is None:  # no declared table: its constructor validates
                ms.make()
        except UnknownMethodError as exc:
            raise SweepError(f"methods.{m}: {exc}") from exc
        except (ParamError, TypeError, ValueError) as exc:
            raise SweepError(f"methods.{m}: bad parameters: {exc}") from exc
        except Exception as exc:  # a constructor that raises anything else
            raise SweepError(
                f"methods.{m}: constructing it failed: {type(exc).__name__}: {exc}"
            ) from exc
        out.append(ms)
    slugs: dict[str, str] = {}
    for ms in out:
        key = slug(ms.name)
        if key in slugs:
            raise SweepError(
                f"methods {slugs[key]!r} and {ms.name!r} map to the same run id {key!r}; "
                "rename one of them"
            )
        slugs[key] = ms.name
    return out


def plan(cfg: SweepConfig) -> list[RunSpec]:
    """The runs of a sweep, resolved and validated (names, availability, ranges).

    Every scenario is resolved once per seed (its ranges checked) and every method once
    (its parameters checked against its table) before anything runs; the runs carry the
    resolved objects, so workers do no look-ups.
    """
    try:
        suite = registry.get_suite(cfg.suite)
        scen = tuple(cfg.scenarios) or suite_scenarios(suite)
        for s in scen:
            registry.get_scenario(s)
    except registry.UnknownNameError as exc:
        raise SweepError(str(exc)) from exc
    try:
        seeds = check_option("seeds", suite.seeds if cfg.seeds is None else cfg.seeds)
        if cfg.duration is not None:
            check_option("duration", cfg.duration)
        check_option("time_limit", cfg.time_limit)
        check_option("fidelity_every", cfg.fidelity_every)
    except OptionError as exc:
        raise SweepError(str(exc)) from exc
    methods = _resolve_methods(cfg, tuple(cfg.methods) or suite_methods(suite))
    if not scen or not methods:
        raise SweepError("the selection is empty: no (scenario, method, seed) to run")
    resolved = {}
    for s in scen:
        plugin = registry.get_scenario(s)
        for k in range(seeds):
            try:
                resolved[s, k] = plugin.resolve(
                    k,
                    world=cfg.world,
                    objectives=cfg.objectives,
                    priorities=cfg.priorities,
                    duration=cfg.duration,
                )
            except (ValueError, TypeError) as exc:
                raise SweepError(f"scenario {s!r} (seed {k}): {exc}") from exc
    return [
        RunSpec(
            suite=cfg.suite,
            scenario=resolved[s, k],
            method=m,
            seed=k,
            time_limit=cfg.time_limit,
            fidelity_every=cfg.fidelity_every,
        )
        for s in scen
        for m in methods
        for k in range(seeds)
    ]


def config_of(cfg: SweepConfig) -> dict[str, Any]:
    """The configuration part of a sweep (not the selection), for the folder guard.

    Suites, scenarios, methods and seeds are the selection: one folder may collect several
    suites run with the same configuration (``make bench`` writes ``paper`` and
    ``continuity`` into ``results/``).
    """
    return {
        "method_params": to_plain(dict(cfg.method_params)),
        "world": to_plain(dict(cfg.world)),
        "objectives": to_plain(dict(cfg.objectives)),
        "priorities": to_plain(dict(cfg.priorities)),
        "duration": cfg.duration,
        "fidelity_every": cfg.fidelity_every,
    }


def method_source_hash(ms: MethodSpec) -> str:
    """SHA-256 (16 hex digits) of a method's source files ("" if unknown): the file defining
    its class and the files it imports from the ``methods`` package or its plug-in's folder,
    transitively (:func:`bench.source_hash.source_files`).

    A ``file.py:Class`` spec starts from that file; a ``module:Class`` spec or a registered
    method from the source file of the class's module.
    """
    target = ms.base.rpartition(":")[0] if ":" in ms.base else ""
    path: str | None = None
    module: str | None = None
    if target.endswith(".py") or "/" in target or "\\" in target:
        path = str(Path(target).expanduser())
    else:
        try:
            cls = ms.cls()
            module = cls.__module__
            loaded = sys.modules.get(module)
            path = getattr(loaded, "__file__", None)
            if path is None and target:
                found = importlib.util.find_spec(target)
                path = found.origin if found is not None else None
                module = target
        except Exception:  # unknown source: the settings alone decide
            return ""
    if not path or not Path(path).is_file():
        return ""
    return source_hash(source_files(Path(path), module))


def run_hashes(specs: Iterable[RunSpec]) -> dict[str, tuple[str, str]]:
    """``{run_id: (settings hash, method source hash)}``; the settings hash covers both."""
    sources: dict[str, str] = {}
    out = {}
    for s in specs:
        if s.method.base not in sources:
            sources[s.method.base] = method_source_hash(s.method)
        src = sources[s.method.base]
        out[s.run_id] = (settings_hash({**s.settings(), "method_source": src}), src)
    return out


def _say(text: str) -> None:
    print(text, file=sys.stderr)


def _sweep_info(cfg: SweepConfig, specs: list[RunSpec]) -> dict[str, Any]:
    conf = config_of(cfg)
    return {
        "config": conf,
        "config_hash": settings_hash(conf),
        "selection": {
            "suite": cfg.suite,
            "scenarios": sorted({s.scenario.name for s in specs}),
            "methods": sorted({s.method.name for s in specs}),
            "seeds": sorted({s.seed for s in specs}),
        },
    }


def _todo(
    rdir: ResultsDir, specs: list[RunSpec], hashes: Mapping[str, Any], force: bool
) -> list[RunSpec]:
    """The runs to do, naming each broken run file or trace (one line each)."""
    from bench.integrity import check_folder

    found = check_folder(rdir.root)
    for note in found.notes:
        _say(f"note: {note}; it is rewritten")
    ids = {s.run_id for s in specs}
    for run_id, c in found.runs.items():
        if c.problem:
            what = "rerunning it" if run_id in ids else "not in this sweep, left out of the table"
            _say(f"warning: {c.problem}; {what}")
        elif c.trace == "missing" and run_id in ids and not force:
            _say(f"note: traces/{run_id}.parquet is missing; rerunning the run")
    return [s for s in specs if force or not rdir.is_done(s.run_id, hashes[s.run_id][0])]


def run_sweep(
    cfg: SweepConfig,
    out: str | Path,
    *,
    executor: Any = None,
    force: bool = False,
    progress: bool = True,
    report: bool = True,
    figures: str = "paper",
) -> dict[str, Any]:
    """Run a sweep into ``out``; returns a summary (planned, skipped, ran, failed).

    Finished runs are skipped unless ``force``; every finished run is written atomically
    as soon as it completes. ``figures`` selects the paper's figures 6-8 drawn by the report:
    ``"paper"`` for the paper's two methods, ``"all"`` for every (scenario, method).

    Raises:
        SweepError: bad configuration, an unwritable folder, a folder of another
            configuration (nothing written).
        bench.lock.LockError: another live sweep writes the folder.
        bench.executors.ExecutorError: the executor cannot be reached, or is lost.
    """
    specs = plan(cfg)
    try:
        check_out_dir(out)
    except OptionError as exc:
        raise SweepError(str(exc)) from exc
    rdir = ResultsDir(out)
    sweep_info = _sweep_info(cfg, specs)
    hashes = run_hashes(specs)
    executor = executor or LocalExecutor(2)
    reach = getattr(executor, "check", None)
    if reach is not None:
        reach()  # an unreachable executor fails before anything is written
    created = not rdir.root.exists()
    lock = FolderLock(rdir.root)
    lock.acquire()
    state = {"written": 0, "finished": False}
    try:
        rdir.check_sweep(sweep_info, force, hashes)
        todo = _todo(rdir, specs, hashes, force)
        workers = int(getattr(executor, "workers", 2))
        _say(
            f"{cfg.suite}: {len(specs)} run(s) planned, {len(specs) - len(todo)} already "
            f"finished; running {len(todo)}, {human(sweep_seconds(todo, workers))} on "
            f"{workers} worker(s) (estimated from the reference results)"
        )
        failures = _execute(rdir, executor, specs, todo, hashes, sweep_info, progress, state)
        state["finished"] = True
    except ResultsError as exc:
        raise SweepError(str(exc)) from exc
    finally:
        lock.release()
        if created and not state["written"] and not state["finished"]:
            shutil.rmtree(rdir.root, ignore_errors=True)  # leave no trace of a failed start
    if report:
        from bench.report import write_report

        write_report(rdir.root, figures=figures)
    return {
        "planned": len(specs),
        "skipped": len(specs) - len(todo),
        "ran": len(todo),
        "failed": failures,
        "rows": state.get("rows", 0),
        "out": str(rdir.root),
    }


def _execute(
    rdir: ResultsDir,
    executor: Any,
    specs: list[RunSpec],
    todo: list[RunSpec],
    hashes: Mapping[str, tuple[str, str]],
    sweep_info: Mapping[str, Any],
    progress: bool,
    state: dict[str, Any],
) -> int:
    """Run ``todo``, writing each run as it finishes; returns the number of failures.

    ``sweep.json`` is written before the first run file; the tables and ``meta.json``
    after the last (also after an interrupt), or not at all when no run was written and
    the sweep did not finish.
    """
    failures = 0
    t0 = time.monotonic()
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="run", file=sys.stderr, dynamic_ncols=True)
        bar.set_postfix(failed=0, skipped=len(specs) - len(todo))
    results = executor.map(todo)
    ok = False
    try:
        for spec, (row, data) in results:
            row = dict(row)
            row["run_id"] = spec.run_id
            row["settings_hash"], row["method_source_hash"] = hashes[spec.run_id]
            row["config_hash"] = sweep_info["config_hash"]
            row["executor"] = executor.name
            if not state["written"]:
                rdir.write_sweep(sweep_info)
            rdir.write_run(spec.run_id, row, data)
            state["written"] += 1
            if row.get("status") != "ok":
                failures += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=failures, skipped=len(specs) - len(todo))
        ok = True
    finally:
        close = getattr(results, "close", None)
        if close is not None:
            close()  # an early stop ends the runs in flight
        if bar is not None:
            bar.close()
        if ok and not state["written"]:
            rdir.write_sweep(sweep_info)
        if ok or state["written"]:
            state["rows"] = len(rdir.write_table())
            write_meta(
                rdir.root,
                sweep_info,
                {"executor": executor.describe(), "sweep_wall_s": time.monotonic() - t0},
            )
    return failures
