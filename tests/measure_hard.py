"""Today's exact methods and the oracle against the reference, on the hard generator.

Run ``python tests/measure_hard.py [--n 1000]`` (from the repository root, one BLAS thread):
for every seed of ``range(n)`` it builds :func:`hard_problems.hard_problem`, solves the
reference (:func:`reference_lexico.reference`; unconfirmed references are excluded from
every count) and each method, and prints one table row per method:

* ``counted``: problems with a confirmed reference;
* ``match``: every level residual within ``TOL`` = 1e-6 of the reference, relative to the
  level's scale (:func:`reference_lexico.level_scales`);
* ``worse>1e-6`` / ``worse>1e-4``: lexicographically worse: the first level off by more than
  the tolerance (relative) is worse than the reference;
* ``worst excess``: the largest absolute excess ``r_method - r_ref`` at that first level (and
  the seed);
* ``better``: lexicographically better than the reference by more than 1e-6 (a negative
  gap: a finding about the reference or a method that breaks a higher level's optimum);
* ``beaten``: worse at some level, but below a level where the answer is lower than the
  reference by more than 1e-9 of its scale (the answer is a witness that the reference is
  not exact there: ``make_hard_reference.judge``), so not judged;
* ``ok=False``: the method said it failed (the oracle: raised);
* ``kkt-fail``: (oracle only) answers that fail the oracle's own check
  ``methods.hqp_daqp.verify_lexicographic``;
* ``flagged``: ok=True answers with a diagnostic saying a fallback was taken (cascade level
  fallbacks or minimum-norm fallbacks; DAQP's cascade fallback or rho retries);
* time: total and median solve time.

The cascades keep their solver objects between problems, as in a closed loop (warm starts
from an unrelated previous problem of the same shape); ``...[fresh]`` rows use a new instance
per problem (cold). The seeds of the failures go to ``--out`` (JSON); ``--records`` saves
every record and ``--merge`` summarizes saved records (runs split over seeds);
``--rejudge`` (with ``--merge``) judges saved records against a recomputed reference;
``--fixture`` takes the references from ``tests/fixtures/hard_reference.json``
(``tests/make_hard_reference.py``) instead of solving them; ``--explain SEED ...`` prints
the mechanism probes of :func:`explain`.

Importable: :func:`measure` and :func:`summarize` are what the slow tests use.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

# this checkout's bench/ and methods/ (not the editable install's), then the test helpers
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from hard_problems import hard_problem
from reference_lexico import lex_compare, reference, residuals

TOL = 1e-6
TOL_BIG = 1e-4
ORACLE = "oracle"
METHODS: tuple[str, ...] = (
    "hqp_daqp",
    ORACLE,
    "cascade_qp.proxsuite",
    "cascade_qp.osqp",
    "cascade_qp.cvxpy",
)
FRESH: tuple[str, ...] = ("cascade_qp.proxsuite", "cascade_qp.osqp")
ORACLE_LOCATIONS: tuple[str, ...] = ("methods.oracle", "methods.hqp_daqp")
DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "hard_failing_seeds.json"
"""Where the failing seeds go (an ignored folder: they are an output, not a fixture)."""


def _same_tree(modname: str) -> bool:
    """True when ``modname`` would load from the ``methods`` package already imported.

    An editable install maps missing submodules of ``methods`` to its own tree: from a
    checkout without ``methods/oracle.py``, ``import methods.oracle`` would load another
    checkout's oracle (and register its methods twice).
    """
    import importlib.util

    import methods

    try:
        spec = importlib.util.find_spec(modname)
    except (ImportError, ValueError):
        return False
    if spec is None or spec.origin is None:
        return False
    root = Path(methods.__file__).resolve().parent
    return Path(spec.origin).resolve().is_relative_to(root)


def _oracle_module():
    errors = []
    for mod in ORACLE_LOCATIONS:
        if not _same_tree(mod):
            errors.append(f"{mod}: not in this checkout")
            continue
        try:
            m = importlib.import_module(mod)
        except ImportError as exc:
            errors.append(f"{mod}: {exc}")
            continue
        if hasattr(m, "lexicographic_optimum"):
            return m
        errors.append(f"{mod}: no lexicographic_optimum")
    raise ImportError("no lexicographic_optimum: " + "; ".join(errors))


def resolve_oracle() -> Callable:
    """``lexicographic_optimum`` from the first module of :data:`ORACLE_LOCATIONS` (in this
    checkout) having it."""
    return _oracle_module().lexicographic_optimum


def resolve_verify() -> Callable | None:
    """The oracle's own KKT check, wherever it lives (None when there is none)."""
    try:
        m = _oracle_module()
        check = m.verify_lexicographic
        build_tasks = m.build_tasks
    except (ImportError, AttributeError):
        return None
    return lambda stack, y: check(build_tasks(stack), y) >= 0


def _oracle_call(fn: Callable, stack) -> tuple[bool, np.ndarray | None, str, dict]:
    """(ok, y, reason, diag) of an oracle call: a tuple (y, residuals) or an answer object
    with ``y`` and ``verified`` (an unverified answer counts as ok=False: flagged)."""
    try:
        out = fn(stack)
    except Exception as exc:
        return False, None, f"{type(exc).__name__}: {exc}", {}
    if hasattr(out, "verified"):
        return bool(out.verified), np.asarray(out.y, dtype=float), getattr(out, "reason", ""), {}
    y = out[0]
    return True, np.asarray(y, dtype=float), "", {}


@dataclass
class Record:
    """One (method, problem) outcome."""

    method: str
    seed: int
    ok: bool
    reason: str
    seconds: float
    residuals: list[float] | None
    sign: int = 0  # +1 worse, -1 better, 0 within TOL (lexicographic, relative)
    level: int = -1
    big: bool = False  # worse by more than TOL_BIG
    excess: float = 0.0  # absolute r - r_ref at the first differing level
    excess_rel: float = 0.0
    beaten: bool = False  # worse only below a level where the answer beats the reference
    kkt_fail: bool = False
    flagged: bool = False
    diag: dict = field(default_factory=dict)
    wide_mixed_level: bool = False  # the first differing level is mixed with m > n


@dataclass
class ProblemResult:
    seed: int
    confirmed: bool
    reason: str
    ref_residuals: list[float]
    scales: list[float]
    records: list[Record]
    ref_seconds: float


def _flagged(name: str, diag: dict) -> bool:
    keys = (
        "fallback_levels",
        "fallback_min_norm",
        "cold_resolve",
        "level_fallbacks",
        "min_norm_fallback",
        "fallback",
        "rho_retries",
    )
    return any(float(diag.get(k, 0.0)) > 0.0 for k in keys)


def measure(
    seeds: Iterable[int],
    methods: tuple[str, ...] = METHODS,
    fresh: tuple[str, ...] = FRESH,
    progress: bool = False,
    norm_spread: bool = True,
    fixture: dict[int, dict] | None = None,
) -> list[ProblemResult]:
    """Solve every problem by the reference and each method (module docstring).

    ``fixture``: precomputed references by seed (:func:`make_hard_reference.load`), used
    instead of solving the reference; a seed whose generated Stack no longer has the
    fixture's checksum raises (regenerate the fixture)."""
    import warnings

    from bench.registry import make_method

    warnings.simplefilter("ignore")
    oracle = resolve_oracle() if ORACLE in methods else None
    verify = resolve_verify()
    persistent = {name: make_method(name) for name in methods if name != ORACLE}
    out: list[ProblemResult] = []
    seeds = list(seeds)
    t_start = time.perf_counter()
    for i, seed in enumerate(seeds):
        prob = hard_problem(seed, norm_spread=norm_spread)
        stack = prob.stack
        t0 = time.perf_counter()
        ref = reference(stack) if fixture is None else _stored_reference(fixture, seed, stack)
        t_ref = time.perf_counter() - t0
        records = []
        runs: list[tuple[str, Callable]] = []
        for name in methods:
            if name == ORACLE:
                runs.append((name, lambda s: _oracle_call(oracle, s)))
            else:
                runs.append((name, lambda s, m=persistent[name]: _method_call(m, s)))
        for name in fresh:
            if name in methods:
                runs.append((f"{name}[fresh]", lambda s, n=name: _method_call(make_method(n), s)))
        for label, call in runs:
            t0 = time.perf_counter()
            ok, y, reason, diag = call(stack)
            dt = time.perf_counter() - t0
            rec = Record(label, seed, ok, reason, dt, None, diag=diag)
            if y is not None:
                r = residuals(stack, y)
                rec.residuals = r.tolist()
                if label == ORACLE and verify is not None:
                    try:
                        rec.kkt_fail = bool(verify(stack, y))
                    except Exception:
                        rec.kkt_fail = True
            rec.flagged = _flagged(label, diag)
            if ok and rec.residuals is not None:
                _judge_record(rec, np.array(rec.residuals), ref, prob)
            records.append(rec)
        out.append(
            ProblemResult(
                seed=seed,
                confirmed=ref.confirmed,
                reason=ref.reason,
                ref_residuals=ref.residuals.tolist(),
                scales=ref.scales.tolist(),
                records=records,
                ref_seconds=t_ref,
            )
        )
        if progress and (i + 1) % 25 == 0:
            el = time.perf_counter() - t_start
            print(f"  {i + 1}/{len(seeds)} problems, {el:.0f} s", file=sys.stderr, flush=True)
    return out


def measure_parallel(seeds: Iterable[int], workers: int, **kwargs) -> list[ProblemResult]:
    """:func:`measure` over ``workers`` processes (contiguous chunks of the seeds, each with
    its own persistent method instances), results in seed order."""
    seeds = list(seeds)
    workers = max(1, min(workers, len(seeds)))
    if workers == 1:
        return measure(seeds, **kwargs)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    chunks = [list(c) for c in np.array_split(np.array(seeds, dtype=int), workers)]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        parts = list(pool.map(functools.partial(_measure_chunk, kwargs), chunks))
    return sorted((pr for part in parts for pr in part), key=lambda pr: pr.seed)


def _measure_chunk(kwargs: dict, seeds: list[int]) -> list[ProblemResult]:
    os.environ["OMP_NUM_THREADS"] = "1"
    return measure([int(s) for s in seeds], **kwargs)


def _stored_reference(fixture: dict[int, dict], seed: int, stack) -> SimpleNamespace:
    """The fixture's reference of ``seed``, with the fields of ``reference_lexico.Reference``
    that the judgement reads."""
    from make_hard_reference import stack_checksum

    row = fixture[seed]
    if row["checksum"] != stack_checksum(stack):
        raise RuntimeError(
            f"seed {seed}: the generator changed since the fixture was made; regenerate it "
            "(python tests/make_hard_reference.py)"
        )
    return SimpleNamespace(
        confirmed=bool(row["confirmed"]),
        reason=row["reason"],
        residuals=np.asarray(row["residuals"], dtype=float),
        scales=np.asarray(row["scales"], dtype=float),
    )


def _method_call(m, stack) -> tuple[bool, np.ndarray | None, str, dict]:
    try:
        cmd = m.solve(stack)
    except Exception as exc:
        return False, None, f"{type(exc).__name__}: {exc}", {}
    y = cmd.y if cmd.ok else None
    if y is not None and not np.isfinite(y).all():
        return False, None, "non-finite y", dict(cmd.diagnostics)
    return bool(cmd.ok), y, cmd.reason, dict(cmd.diagnostics)


def summarize(results: list[ProblemResult]) -> dict[str, dict]:
    """Per method: the counts of the module docstring (confirmed problems only)."""
    table: dict[str, dict] = {}
    for pr in results:
        for rec in pr.records:
            row = table.setdefault(
                rec.method,
                {
                    "counted": 0,
                    "match": 0,
                    "worse_1e-6": 0,
                    "worse_1e-4": 0,
                    "worst_excess": 0.0,
                    "worst_excess_rel": 0.0,
                    "worst_seed": -1,
                    "better": 0,
                    "beaten": 0,
                    "ok_false": 0,
                    "kkt_fail": 0,
                    "kkt_fail_and_worse": 0,
                    "kkt_pass_and_worse": 0,
                    "flagged": 0,
                    "flagged_and_worse": 0,
                    "worse_wide_mixed": 0,
                    "seconds": [],
                    "seeds": {
                        "worse_1e-6": [],
                        "worse_1e-4": [],
                        "better": [],
                        "ok_false": [],
                        "beaten": [],
                    },
                },
            )
            row["seconds"].append(rec.seconds)
            if not pr.confirmed:
                continue
            row["counted"] += 1
            row["kkt_fail"] += rec.kkt_fail
            row["flagged"] += rec.flagged and rec.ok
            if not rec.ok:
                row["ok_false"] += 1
                row["seeds"]["ok_false"].append(pr.seed)
                continue
            if rec.sign == 0:
                row["match"] += 1
            elif rec.sign < 0:
                row["better"] += 1
                row["seeds"]["better"].append(pr.seed)
            elif rec.beaten:  # a witness that the reference is not exact above: not judged
                row["beaten"] += 1
                row["seeds"]["beaten"].append(pr.seed)
            else:
                row["worse_1e-6"] += 1
                row["seeds"]["worse_1e-6"].append(pr.seed)
                row["worse_wide_mixed"] += rec.wide_mixed_level
                row["flagged_and_worse"] += rec.flagged
                if rec.method == ORACLE:
                    row["kkt_fail_and_worse"] += rec.kkt_fail
                    row["kkt_pass_and_worse"] += not rec.kkt_fail
                if rec.big:
                    row["worse_1e-4"] += 1
                    row["seeds"]["worse_1e-4"].append(pr.seed)
                if rec.excess > row["worst_excess"]:
                    row["worst_excess"] = rec.excess
                    row["worst_excess_rel"] = rec.excess_rel
                    row["worst_seed"] = pr.seed
    for row in table.values():
        s = np.array(row.pop("seconds"))
        row["total_s"] = float(s.sum())
        row["median_ms"] = float(np.median(s) * 1e3) if s.size else math.nan
    return table


def format_table(results: list[ProblemResult], table: dict[str, dict]) -> str:
    n = len(results)
    conf = sum(pr.confirmed for pr in results)
    t_ref = sum(pr.ref_seconds for pr in results)
    lines = [
        f"{n} problems, {conf} with a confirmed reference ({n - conf} excluded); "
        f"reference {t_ref:.0f} s; tolerance {TOL:g} relative to the level scale",
        f"{'method':30s} {'counted':>7s} {'match':>6s} {'worse>1e-6':>10s} {'>1e-4':>6s} "
        f"{'worst excess (rel) [seed]':>30s} {'better':>6s} {'beaten':>6s} {'ok=F':>5s} "
        f"{'kkt-fail':>8s} "
        f"{'flagged':>7s} {'total s':>8s} {'med ms':>7s}",
    ]
    for name, r in table.items():
        worst = (
            f"{r['worst_excess']:.3g} ({r['worst_excess_rel']:.2g}) [{r['worst_seed']}]"
            if r["worse_1e-6"]
            else "-"
        )
        kkt = str(r["kkt_fail"]) if name == ORACLE else "-"
        lines.append(
            f"{name:30s} {r['counted']:7d} {r['match']:6d} {r['worse_1e-6']:10d} "
            f"{r['worse_1e-4']:6d} {worst:>30s} {r['better']:6d} {r['beaten']:6d} "
            f"{r['ok_false']:5d} {kkt:>8s} "
            f"{r['flagged']:7d} {r['total_s']:8.1f} {r['median_ms']:7.2f}"
        )
    return "\n".join(lines)


def save(results: list[ProblemResult], table: dict[str, dict], path: Path) -> None:
    data = {
        "generator": "tests/hard_problems.py: hard_problem(seed)",
        "reference": "tests/reference_lexico.py: reference(stack)",
        "tolerance": TOL,
        "n": len(results),
        "unconfirmed": [pr.seed for pr in results if not pr.confirmed],
        "methods": {
            name: {k: v for k, v in row.items() if k != "seeds"} | {"seeds": row["seeds"]}
            for name, row in table.items()
        },
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1) + "\n")


def explain(seed: int, norm_spread: bool = True) -> str:
    """The mechanism probes of one problem: DAQP under each row normalization and rho_soft
    (its exit flag, its level residuals and the oracle's own KKT check), the proxsuite
    cascade's level fallbacks, cold and at tight tolerance."""
    import warnings

    import methods.hqp_daqp as H
    from methods.cascade_qp import CascadeQpProxsuite

    from methods.qp_formulation import DEFAULT_OPTIONS, build_tasks

    warnings.simplefilter("ignore")
    prob = hard_problem(seed, norm_spread=norm_spread)
    st = prob.stack
    ref = reference(st)
    tasks = build_tasks(st)
    np.set_printoptions(precision=4, linewidth=200)
    out = [f"seed {seed}: reference confirmed={ref.confirmed} {ref.residuals}", prob.describe()]
    for norm in H.ROW_NORMALIZATIONS:
        hqp = H.build_hierarchy_fast(st, DEFAULT_OPTIONS, 1.0, norm)
        for rho in (1e-6, 1e-7, 1e-8, 1e-10):
            y, why, it = H.solve_hierarchy(hqp, 1e-9, rho, 1000, check=False)
            if y is None:
                out.append(f"  daqp {norm:5s} rho_soft={rho:g}: {why}")
                continue
            kkt = H.verify_lexicographic(tasks, y)
            check = "passes" if kkt < 0 else f"fails at level {kkt}"
            out.append(
                f"  daqp {norm:5s} rho_soft={rho:g}: iters {it:4d}, KKT check {check:16s}: "
                f"{residuals(st, y)}"
            )
    for label, kw in (("default", {}), ("eps_abs=1e-10", {"eps_abs": 1e-10})):
        cmd = CascadeQpProxsuite(**kw).solve(st)
        diag = {k: v for k, v in cmd.diagnostics.items() if k != "qp_levels"}
        res = residuals(st, cmd.y) if cmd.ok else cmd.reason
        out.append(f"  cascade_qp.proxsuite {label} (cold): ok={cmd.ok} {diag} {res}")
    return "\n".join(out)


def rejudge(
    results: list[ProblemResult], progress: bool = False, norm_spread: bool = True
) -> list[ProblemResult]:
    """The same method records judged against a freshly computed reference (after a change
    of the reference or of its confirmation rule; the methods are not solved again)."""
    out = []
    for i, pr in enumerate(results):
        prob = hard_problem(pr.seed, norm_spread=norm_spread)
        t0 = time.perf_counter()
        ref = reference(prob.stack)
        t_ref = time.perf_counter() - t0
        recs = []
        for rec in pr.records:
            new = Record(**asdict(rec))
            new.sign, new.level, new.big, new.excess, new.excess_rel = 0, -1, False, 0.0, 0.0
            new.wide_mixed_level = False
            if new.ok and new.residuals is not None:
                _judge_record(new, np.array(new.residuals), ref, prob)
            recs.append(new)
        out.append(
            ProblemResult(
                pr.seed,
                ref.confirmed,
                ref.reason,
                ref.residuals.tolist(),
                ref.scales.tolist(),
                recs,
                t_ref,
            )
        )
        if progress and (i + 1) % 25 == 0:
            print(f"  rejudged {i + 1}/{len(results)}", file=sys.stderr, flush=True)
    return out


def _judge_record(rec: Record, r: np.ndarray, ref, prob) -> None:
    from make_hard_reference import BEATEN, judge

    rec.sign, rec.level = lex_compare(r, ref.residuals, ref.scales, TOL)
    if rec.sign > 0:
        rec.beaten = judge(r, ref.residuals, ref.scales)[0] == BEATEN
    if rec.sign:
        k = rec.level
        rec.excess = float(r[k] - ref.residuals[k])
        rec.excess_rel = rec.excess / float(ref.scales[k])
        rec.big = rec.sign > 0 and lex_compare(r, ref.residuals, ref.scales, TOL_BIG)[0] > 0
        lv = prob.levels[k]
        rec.wide_mixed_level = lv.kind == "mixed" and lv.m > prob.stack.n


def load(paths: Iterable[Path]) -> list[ProblemResult]:
    """ProblemResults saved with ``--records`` (several runs merged, in seed order)."""
    out = []
    for path in paths:
        for d in json.loads(Path(path).read_text()):
            recs = [Record(**r) for r in d.pop("records")]
            out.append(ProblemResult(**d, records=recs))
    return sorted(out, key=lambda pr: pr.seed)


def _load_fixture(path: Path) -> dict[int, dict]:
    from make_hard_reference import load as load_fixture

    return load_fixture(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="problems (seeds 0..n-1)")
    ap.add_argument("--start", type=int, default=0, help="first seed")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="failing seeds (JSON)")
    ap.add_argument("--records", type=Path, default=None, help="every record (JSON)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--fresh", default=",".join(FRESH), help="methods also run cold")
    ap.add_argument("--merge", type=Path, nargs="*", help="summarize saved --records files")
    ap.add_argument("--explain", type=int, nargs="*", help="print the mechanism probes of seeds")
    ap.add_argument("--rejudge", action="store_true", help="with --merge: recompute the reference")
    ap.add_argument("--workers", type=int, default=1, help="processes (seeds split)")
    ap.add_argument(
        "--fixture",
        type=Path,
        nargs="?",
        const=Path(__file__).resolve().parent / "fixtures" / "hard_reference.json",
        help="take the references from this fixture (default tests/fixtures/"
        "hard_reference.json) instead of solving them",
    )
    ap.add_argument(
        "--no-norm-spread", action="store_true", help="the same hierarchies, rows of norm ~1"
    )
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.explain:
        for seed in args.explain:
            print(explain(seed, norm_spread=not args.no_norm_spread))
        return 0
    methods = tuple(m for m in args.methods.split(",") if m)
    fresh = tuple(m for m in args.fresh.split(",") if m)
    if args.merge:
        results = load(args.merge)
        if args.rejudge:
            results = rejudge(results, progress=True, norm_spread=not args.no_norm_spread)
    else:
        results = measure_parallel(
            range(args.start, args.start + args.n),
            args.workers,
            methods=methods,
            fresh=fresh,
            progress=True,
            norm_spread=not args.no_norm_spread,
            fixture=_load_fixture(args.fixture) if args.fixture else None,
        )
    table = summarize(results)
    print(format_table(results, table))
    save(results, table, args.out)
    if args.records is not None and (args.rejudge or not args.merge):
        args.records.write_text(json.dumps([asdict(pr) for pr in results]) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
