"""Hostile input: every bad option, configuration file, method file and corrupt results
folder gives one clear line and its exit code, and nothing is written.

The cases run in-process through ``bench.cli.main`` (no subprocess per case); each runs in
its own copy-free working folder whose tree is compared before and after. The report's
figures are stubbed out where a case reaches ``write_report`` (``test_harness`` draws the
real ones), so the whole table runs in seconds.
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest

from bench import cli

HERE = Path(__file__).resolve().parent
FAULTY = HERE / "plugins" / "faulty.py"
SWEEP = ["run", "--suite", "smoke", "--scenarios", "smoke_paper", "--no-progress"]
RENDER = ["render", "--scenario", "smoke_paper", "--method", "simetti", "--no-progress"]


@dataclass(frozen=True)
class Case:
    """One bad input: argv (``{w}`` is the working folder), expected stderr regex, code."""

    id: str
    argv: tuple[str, ...]
    match: str
    code: int = 2


TOMLS: dict[str, tuple[bytes, str]] = {
    "latin1": (b'suite = "smoke"\n# caf\xe9\n', r"not UTF-8 text \(byte 21\)"),
    "invalid": (b"suite = [\n", r"not valid TOML"),
    "unknown-key": (b'suite = "smoke"\nspeed = 1\n', r"unknown key 'speed'"),
    "seeds-str": (b'suite = "smoke"\nseeds = "two"\n', r"seeds = 'two' is not valid"),
    "seeds-0": (b'suite = "smoke"\nseeds = 0\n', r"seeds = 0 is out of range"),
    "seeds-1e26": (b'suite = "smoke"\nseeds = 1e26\n', r"seeds = 1e\+26 is not an integer"),
    "seeds-huge": (b'suite = "smoke"\nseeds = 100000000\n', r"seeds = 100000000 is out"),
    "duration-nan": (b'suite = "smoke"\nduration = nan\n', r"duration = nan is out of range"),
    "duration-inf": (b'suite = "smoke"\nduration = inf\n', r"duration = inf is out of range"),
    "duration-0": (b'suite = "smoke"\nduration = 0.0\n', r"duration = 0.0 is out of range"),
    "duration-1e9": (b'suite = "smoke"\nduration = 1e9\n', r"duration = 1000000000.0 is out"),
    "time-limit-0": (b'suite = "smoke"\ntime_limit = 0\n', r"time_limit = 0 is out of range"),
    "time-limit-nan": (b'suite = "smoke"\ntime_limit = nan\n', r"time_limit = nan is out"),
    "time-limit-big": (b'suite = "smoke"\ntime_limit = 1e12\n', r"time_limit = 1e\+12|is out"),
    "methods-empty": (b'suite = "smoke"\nmethods = []\n', r"methods is empty"),
    "scenarios-empty": (b'suite = "smoke"\nscenarios = []\n', r"scenarios is empty"),
    "methods-twice": (b'suite = "smoke"\nmethods = ["classical", "classical"]\n', r"twice"),
    "scenarios-str": (b'suite = "smoke"\nscenarios = "smoke_paper"\n', r"a list of names"),
    "suite-int": (b"suite = 3\n", r"suite must be a string, got 3"),
    "no-suite": (b"seeds = 1\n", r"no suite: set suite"),
    "empty": (b"", r"no suite: set suite"),
    "methods-table-3": (b'suite = "smoke"\n[methods]\nsimetti = 3\n', r"must be a table"),
    "bom-garbage": (b"\xff\xfe\x00s\x00", r"not UTF-8 text"),
}
"""Bad configuration files: (bytes, expected message)."""


def _range(flag: str, text: str) -> str:
    return rf"error: argument {flag}: '?{re.escape(text)}'? .*it must be"


def _cases() -> list[Case]:
    c: list[Case] = []
    out = ("--out", "{w}/out")
    c.append(Case("run-duration=-inf", (*SWEEP, *out, "--duration=-inf"), r"-inf is out of range"))
    for v in ("0", "-1", "nan", "inf", "1e9", "3600.5", "abc", "1e400"):
        c.append(
            Case(f"run-duration-{v}", (*SWEEP, *out, "--duration", v), _range("--duration", v))
        )
    for v in ("0", "-5", "nan", "inf", "1e12", "86401", "x"):
        c.append(
            Case(
                f"run-time-limit-{v}", (*SWEEP, *out, "--time-limit", v), _range("--time-limit", v)
            )
        )
    for v in ("0", "-1", "65", "1.5", "two"):
        c.append(Case(f"run-workers-{v}", (*SWEEP, *out, "--workers", v), _range("--workers", v)))
    for v in ("0", "-1", "1001", "100000000", "1e26", "2.5", "x"):
        c.append(Case(f"run-seeds-{v}", (*SWEEP, *out, "--seeds", v), _range("--seeds", v)))
    zero = f"{FAULTY}:Zero"
    c += [
        Case("run-executor", (*SWEEP, "--executor", "ray"), r"argument --executor: invalid choice"),
        Case("run-dask-no-address", (*SWEEP, *out, "--executor", "dask"), r"needs --address"),
        Case("run-no-suite", ("run", *out), r"run needs --suite or --config"),
        Case("run-suite", ("run", "--suite", "nosuch", *out), r"'nosuch' is not a suite; avail"),
        Case(
            "run-scenario",
            ("run", "--suite", "smoke", "--scenarios", "atlantis", *out),
            r"'atlantis' is not a scenario; available",
        ),
        Case("run-method", (*SWEEP, *out, "--methods", "nosuch"), r"'nosuch' is not a method"),
        Case(
            "run-method-twice",
            (*SWEEP, *out, "--methods", "simetti", "simetti"),
            r"'simetti' is selected twice",
        ),
        Case(
            "run-same-run-id",
            (*SWEEP, *out, "--methods", "{w}/m/ok.py:M", "{w}/m_ok.py:M"),
            r"map to the same run id",
        ),
        Case("run-methods-empty", (*SWEEP, *out, "--methods"), r"expected at least one argument"),
        Case("run-unknown-flag", (*SWEEP, *out, "--sedes", "2"), r"unrecognized arguments"),
        Case("run-bad-variant", (*SWEEP, *out, "--methods", "simetti[nosuch=1]"), r"nosuch"),
        Case("run-inline-syntax", (*SWEEP, *out, "--methods", "simetti[=]"), r"TOML literal"),
        Case(
            "run-init-raises",
            (*SWEEP, *out, "--methods", "{w}/m/init_raises.py:Broken"),
            r"methods\..*init_raises.py:Broken: constructing it failed: RuntimeError: no GPU",
        ),
        Case(
            "run-shadow-builtin",
            (*SWEEP, *out, "--methods", "{w}/m/shadow.py:Shadow"),
            r"method name 'simetti' is registered twice "
            r"\(methods\.activation\.simetti and .*shadow",
        ),
        Case(
            "run-import-error",
            (*SWEEP, *out, "--methods", "{w}/m/import_error.py:M"),
            r"importing .*import_error.py' failed: ModuleNotFoundError",
        ),
        Case(
            "run-syntax-error",
            (*SWEEP, *out, "--methods", "{w}/m/syntax.py:M"),
            r"importing .*syntax.py' failed: .*SyntaxError",
        ),
        Case("run-no-file", (*SWEEP, *out, "--methods", "{w}/m/none.py:M"), r"no such file"),
        Case(
            "run-not-a-method",
            (*SWEEP, *out, "--methods", "{w}/m/ok.py:helper"),
            r"'helper' is not a Method subclass",
        ),
        Case("run-no-module", (*SWEEP, *out, "--methods", "no_such_mod:M"), r"importing module"),
        Case("run-zero-ok-but-bad-param", (*SWEEP, *out, "--methods", f"{zero}[step=1, x=2]"), "x"),
    ]
    sets = {
        "methods=[]": r"methods is empty; name at least one",
        "scenarios=[]": r"scenarios is empty; name at least one",
        "seeds=0": r"seeds = 0 is out of range; it must be an integer in \[1, 1000\]",
        "seeds=1e26": r"seeds = 1e\+26 is not an integer",
        "seeds=nan": r"seeds = nan is not an integer",
        "seeds=true": r"seeds = True is not valid",
        "duration=nan": r"duration = nan is out of range; it must be a finite number in \(0, 3600",
        "duration=inf": r"duration = inf is out of range",
        "duration=0": r"duration = 0 is out of range",
        "duration=1e9": r"duration = 1000000000.0 is out of range",
        'duration="1"': r"duration = '1' is not valid",
        "time_limit=0": r"time_limit = 0 is out of range; it must be a finite number in \(0, 864",
        "time_limit=nan": r"time_limit = nan is out of range",
        "time_limit=1e12": r"time_limit = 1000000000000.0 is out of range",
        "fidelity_every=-1": r"fidelity_every = -1 is out of range",
        "fidelity_every=1.5": r"fidelity_every = 1.5 is not an integer",
        "speed=1": r"unknown key 'speed'; valid keys: suite",
        "seeds.x=1": r"'seeds' is a single value and has no sub-keys",
        "seeds": r"expected KEY=VALUE",
        'methods=["simetti","simetti"]': r"'simetti' is selected twice",
        "methods=[1]": r"method names are strings",
        "suite=nosuch": r"'nosuch' is not a suite",
        "world=3": r"world must be a table",
        "methods.simetti=3": r"expected a table of parameters",
    }
    for item, match in sets.items():
        c.append(Case(f"set-{item}", (*SWEEP, *out, "--set", item), match))
    for v, match in {
        "{w}/afile": r"--out '.*afile': '.*afile' is a file, not a folder",
        "{w}/afile/sub": r"lies under '.*afile', which is a file",
        "/proc/ineqbench_out": r"cannot write in '/proc'",
        "/sys/ineqbench_out": r"cannot write in '/sys'",
        "{w}/a\x00b": r"is not a usable path",
    }.items():
        c.append(Case(f"run-out-{v.replace('{w}', '')}", (*SWEEP, "--out", v), match))
    for name, (_, match) in TOMLS.items():
        c.append(Case(f"toml-{name}", ("run", "--config", f"{{w}}/cfg/{name}.toml", *out), match))
    c += [
        Case("toml-missing", ("run", "--config", "{w}/cfg/none.toml", *out), r"no such config"),
        Case("toml-is-dir", ("run", "--config", "{w}/cfg", *out), r"cannot read"),
    ]
    for argv, match in {
        ("--duration", "inf"): _range("--duration", "inf"),
        ("--duration", "nan"): _range("--duration", "nan"),
        ("--duration", "0"): _range("--duration", "0"),
        ("--seed", "-1"): _range("--seed", "-1"),
        ("--seed", "x"): _range("--seed", "x"),
        ("--fps", "0"): _range("--fps", "0"),
        ("--fps", "1e9"): _range("--fps", "1e9"),
        ("--width", "10"): _range("--width", "10"),
        ("--height", "0"): _range("--height", "0"),
        ("--time-limit", "0"): _range("--time-limit", "0"),
        ("--out", "/sys/x.mp4"): r"cannot write in '/sys'",
        ("--out", "{w}/cfg"): r"is a folder; give a file name",
        ("--out", "{w}/x.avi"): r"unknown video format; use one of .mp4, .gif",
        ("--out", "{w}/afile/x.mp4"): r"'.*afile' is a file, not a folder",
        ("--width", "641", "--out", "{w}/v.mp4"): r"MP4 frames need an even width",
    }.items():
        c.append(Case(f"render{'-'.join(argv)}", (*RENDER, *argv), match))
    c += [
        Case(
            "render-scenario",
            ("render", "--scenario", "nosuch", "--method", "simetti", "--out", "{w}/v.gif"),
            r"'nosuch' is not a scenario",
        ),
        Case(
            "render-method",
            ("render", "--scenario", "smoke_paper", "--method", "nosuch", "--out", "{w}/v.gif"),
            r"'nosuch' is not a method",
        ),
    ]
    for argv, match in {
        ("--methods", "nosuch"): r"'nosuch' is not a method; available",
        ("--methods", "simetti,nosuch"): r"'nosuch' is not a method",
        ("--methods", "simetti[nosuch=1]"): r"nosuch",
        ("--repeats", "-3"): _range("--repeats", "-3"),
        ("--repeats", "0"): _range("--repeats", "0"),
        ("--repeats", "x"): _range("--repeats", "x"),
        ("--block", "0"): _range("--block", "0"),
        ("--sections", "nosuch"): r"unknown section\(s\) \['nosuch'\]",
        ("--sections", ","): r"--sections is empty",
        ("--json", "/proc/x/perf.json"): r"cannot write in '/proc'",
        ("--json", "{w}/cfg"): r"is a folder; give a file name",
    }.items():
        c.append(Case(f"perf{'-'.join(argv)}", ("perf", *argv), match))
    c += [
        Case("report-none", ("report", "{w}/nowhere"), r"'.*nowhere' is not a folder"),
        Case("report-file", ("report", "{w}/afile"), r"is not a folder"),
        Case("report-empty", ("report", "{w}/cfg"), r"is not a results folder \(no runs/"),
        Case("list-nosuch", ("list", "nosuch"), r"argument what: invalid choice"),
        Case("verb-nosuch", ("frobnicate",), r"invalid choice: 'frobnicate'"),
        Case("no-verb", (), r"the following arguments are required: verb"),
    ]
    c.append(
        Case("toml-and-bad-flag", ("run", "--config", "{w}/cfg/ok.toml", "--seeds", "0"), "seeds")
    )
    return c


CASES = _cases()
METHOD_FILES = {
    "m/init_raises.py": (
        "from bench.contract import Method\n"
        "class Broken(Method):\n"
        "    def __init__(self):\n"
        "        raise RuntimeError('no GPU')\n"
        "    def solve(self, stack):\n"
        "        raise AssertionError\n"
    ),
    "m/shadow.py": (
        "from bench.contract import Method\n"
        "from bench.registry import register_method\n"
        "@register_method('simetti', family='x', description='shadows the built-in')\n"
        "class Shadow(Method):\n"
        "    def solve(self, stack):\n"
        "        raise AssertionError\n"
    ),
    "m/import_error.py": "import no_such_module_for_ineqbench\n",
    "m/syntax.py": "def (:\n",
}
OK_METHOD = (
    "import numpy as np\n"
    "from bench.contract import Command, Method\n"
    "def helper():\n"
    "    return 1\n"
    "class M(Method):\n"
    "    def solve(self, stack):\n"
    "        return Command(np.zeros(stack.n_arm), np.zeros(stack.n_vehicle))\n"
)


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    w = tmp_path_factory.mktemp("fuzz")
    (w / "afile").write_text("not a folder\n")
    (w / "cfg").mkdir()
    (w / "m").mkdir()
    for name, text in METHOD_FILES.items():
        (w / name).write_text(text)
    (w / "m" / "ok.py").write_text(OK_METHOD)
    (w / "m_ok.py").write_text(OK_METHOD)
    (w / "cfg" / "ok.toml").write_text('suite = "smoke"\nscenarios = ["smoke_paper"]\n')
    for name, (data, _) in TOMLS.items():
        (w / "cfg" / f"{name}.toml").write_bytes(data)
    return w


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under ``root`` (but bytecode caches) with size and mtime."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if d != "__pycache__"]
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``bench.cli.main(argv)`` in this process: (exit code, stdout, stderr)."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's own exits (code 2)
        code = int(exc.code or 0)
    res = capsys.readouterr()
    return code, res.out, res.err


def test_the_table_holds_at_least_a_hundred_distinct_bad_inputs() -> None:
    assert len(CASES) >= 100
    assert len({c.id for c in CASES}) == len(CASES)
    assert len({c.argv for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_gives_one_line_and_its_exit_code_and_writes_nothing(
    case: Case, work: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(work)
    monkeypatch.setenv("MUJOCO_GL", "egl")  # render's check when mujoco is imported already
    # Python's own bytecode cache of an imported method file is not the benchmark's output
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    before = tree(work)
    argv = [a.replace("{w}", str(work)) for a in case.argv]
    code, _out, err = call(argv, capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == case.code, err
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err
    assert re.search(case.match, lines[0]), lines[0]
    assert lines[0].startswith("error: ")
    assert tree(work) == before
    assert not Path("/proc/ineqbench_out").exists()


# --- corrupt results folders: report and resume ------------------------------------------

SEEDS = ("--seeds", "3", "--duration", "0.2")
VICTIM = "smoke__smoke_paper__{m}__seed1"


@dataclass(frozen=True)
class Corruption:
    """A damage to a finished folder: what ``report`` and resume say, and what reruns."""

    id: str
    path: str  # relative to the folder; {v} is the victim run id
    data: bytes | None  # new content; None deletes; b"DIR" replaces a folder by a file
    report_code: int
    match: str  # a line of both report's and resume's stderr
    rerun: bool  # resume reruns the victim
    resume_code: int = 0


CORRUPTIONS = [
    Corruption("truncated-run", "runs/{v}.json", b'{"run_id": "sm', 1, r"not valid JSON", True),
    Corruption("empty-run", "runs/{v}.json", b"", 1, r"runs/.*seed1.json: not valid JSON", True),
    Corruption("list-run", "runs/{v}.json", b"[1, 2]", 1, r"holds list, not a run record", True),
    Corruption("null-run", "runs/{v}.json", b"null", 1, r"holds null, not a run record", True),
    Corruption("empty-object", "runs/{v}.json", b"{}", 1, r"missing key\(s\) run_id, suite", True),
    Corruption("binary-run", "runs/{v}.json", b"\xff\xfe\x00", 1, r"seed1.json: unreadable", True),
    Corruption("string-seed", "runs/{v}.json", b"SEED", 1, r'seed is "1", expected int', True),
    Corruption("bool-seed", "runs/{v}.json", b"BOOL", 1, r"seed is true, expected int", True),
    Corruption("bad-status", "runs/{v}.json", b"STATUS", 1, r"status is 'great', expected", True),
    Corruption("renamed-run", "runs/{v}.json", b"RUNID", 1, r"run_id is .* but the file", True),
    Corruption("truncated-trace", "traces/{v}.parquet", b"PAR1", 1, r"checksum mismatch", True),
    Corruption(
        "deleted-trace", "traces/{v}.parquet", None, 0, r"parquet is missing|no trace", True
    ),
    Corruption("garbage-meta", "meta.json", b"{{{", 0, r"meta.json: unreadable", False),
    Corruption("list-meta", "meta.json", b"[]", 0, r"meta.json: holds list", False),
    Corruption("garbage-sweep", "sweep.json", b"\x00", 0, r"sweep.json: unreadable", False),
    Corruption("runs-is-file", "runs", b"DIR", 2, r"runs is a file, not a folder", False, 2),
    Corruption("figures-is-file", "figures", b"DIR", 2, r"figures is a file, not a fo", False, 2),
    Corruption("traces-is-file", "traces", b"DIR", 2, r"traces is a file, not a fol", False, 2),
]


def _damage(root: Path, c: Corruption, method: str) -> str:
    victim = VICTIM.format(m=method)
    p = root / c.path.format(v=victim)
    if c.data is None:
        p.unlink()
    elif c.data == b"DIR":
        import shutil

        if p.is_dir():
            shutil.rmtree(p)
        p.write_text("a file where a folder was\n")
    elif c.data in (b"SEED", b"BOOL", b"STATUS", b"RUNID"):
        row = json.loads(p.read_text())
        key, val = {
            b"SEED": ("seed", "1"),
            b"BOOL": ("seed", True),
            b"STATUS": ("status", "great"),
            b"RUNID": ("run_id", "another"),
        }[c.data]
        row[key] = val
        p.write_text(json.dumps(row))
    elif c.data == b"PAR1":
        p.write_bytes(p.read_bytes()[:40])
    else:
        p.write_bytes(c.data)
    return victim


@pytest.fixture(scope="module")
def fake_runs() -> object:
    """Sweeps run no simulation (each run: an instant trace), reports draw no figure and
    record no machine information: the list of run ids the sweeps ran."""
    from bench import executors, report, results
    from bench.results import ResultsDir, trace_to_bytes

    ran: list[str] = []

    def fake_map(self: object, specs: list) -> object:
        for s in specs:
            ran.append(s.run_id)
            tr = pd.DataFrame({"time": [0.01, 0.02], "qdot_cmd/q1": [0.0, 0.0]})
            yield (
                s,
                ({**s.key(), "status": "ok", "reason": "", "success": True}, trace_to_bytes(tr)),
            )

    def stub_report(root: Path, figures: str = "paper") -> Path:
        rdir = ResultsDir(root)
        table = rdir.write_table()
        for run_id in table.get("run_id", []):
            rdir.load_trace(str(run_id))
        (Path(root) / "report.md").write_text(f"{len(table)} rows\n")
        return Path(root) / "report.md"

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(executors.LocalExecutor, "map", fake_map)
        mp.setattr(report, "write_report", stub_report)
        mp.setattr(results, "machine_info", lambda exclude=None: {"commit": "test"})
        yield ran


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory, fake_runs: list[str]) -> tuple:
    """A finished folder of three runs of a throw-away method: (folder, argv, method slug)."""
    import contextlib
    import io

    from bench.runner import slug

    tmp = tmp_path_factory.mktemp("pristine")
    (tmp / "zero.py").write_text(OK_METHOD)
    spec = f"{tmp / 'zero.py'}:M"
    out = tmp / "out"
    argv = [*SWEEP, "--methods", spec, *SEEDS, "--out", str(out)]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(argv) == 0, err.getvalue()
    return out, argv, slug(spec)


@pytest.mark.parametrize("c", CORRUPTIONS, ids=[c.id for c in CORRUPTIONS])
def test_a_corrupt_folder_is_named_by_report_and_repaired_by_resume(
    c: Corruption,
    tmp_path: Path,
    pristine: tuple,
    fake_runs: list[str],
    capsys: pytest.CaptureFixture[str],
) -> None:
    import shutil

    folder, argv, mslug = pristine
    out = tmp_path / "out"
    shutil.copytree(folder, out)
    argv = [*argv[:-1], str(out)]
    fake_runs.clear()
    victim = _damage(out, c, mslug)
    code, _, err = call(["report", str(out)], capsys)
    assert code == c.report_code, err
    assert "Traceback" not in err and re.search(c.match, err), err
    if code != 2:  # the report keeps every sound run (the victim's row too when it is sound)
        rows = pd.read_csv(out / "results.csv")
        sound_victim = c.path.startswith(("traces", "meta", "sweep"))
        assert len(rows) == (3 if sound_victim else 2)
    code, _, err = call(argv, capsys)
    assert code == c.resume_code, err
    assert "Traceback" not in err and re.search(c.match, err), err
    assert fake_runs == ([victim] if c.rerun else [])
    if code == 0:
        assert len(pd.read_csv(out / "results.csv")) == 3
        assert call(["report", str(out)], capsys)[0] == 0  # repaired
