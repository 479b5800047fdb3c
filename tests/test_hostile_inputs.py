"""Hostile input to the newer pieces: named variants and inline method specs (run, --set,
a TOML config, perf), action schedules, the speed table, the findings and the report on
folders written before the newer metric columns existed.

The standard is that of ``test_fuzz``: bad input gives one line ``error: ...`` naming the
valid options and exit code 2, nothing is written, nothing runs; a report section that
cannot be built from an older folder is left out with a warning, and the report is written.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from bench import cli, registry
from bench import speed_table as st
from bench.findings import findings_section
from scenarios.actions import Action, ActionError, ActionSchedule, Trigger

ROOT = Path(__file__).resolve().parent.parent
RUN = ["run", "--suite", "smoke", "--scenarios", "smoke_paper", "--no-progress"]


def _call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    res = capsys.readouterr()
    return code, res.out, res.err


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


# --- method specs: variants, inline parameters, through run, --set, TOML and perf --------

SPECS = {
    "hqp_daqp.dampd": r"did you mean 'hqp_daqp.damped'\? available: .*set_based\.min_norm",
    "simetti.papr": r"did you mean 'simetti.paper'",
    "simetti[eta=": r"unbalanced brackets; write name\[key=value, \.\.\.\]",
    "simetti]": r"unbalanced brackets",
    "simetti[[x]]": r"parameters must be key = TOML literal pairs",
    "simetti[eta=0.1]]": r"parameters must be key = TOML literal pairs",
    "simetti[eta=0.1]": r"unknown parameters \['eta'\]; valid parameters: \['activation'",
    "hqp_daqp.damped[last_level_damping=nan]": r"last_level_damping=nan must be finite \(>= 0\)",
    "hqp_daqp.damped[last_level_damping=-1]": r"last_level_damping=-1.0 is out of range",
    "hqp_daqp.damped[last_level_damping=inf]": r"must be finite",
    "simetti.paper[singular_threshold=0]": r"threshold=0.0 is out of range: must be in \(0, 1e",
    "simetti.paper[singular_damping=-1e-3]": r"singular_damping=-0.001 is out of range",
    'cascade_qp.proxsuite.damped[regularization="a"]': r"must be a float \(>= 0\), got str",
    "cascade_qp.proxsuite.damped[minimum_norm=1]": r"minimum_norm=1 must be a bool",
    'set_based.min_norm[selection="nope"]': r"choose one of \['max_norm', 'min_norm', 'fewest",
    "set_based.min_norm[selection=nope]": r'text in quotes \(name\[key="text"\]\)',
    "idv[singular_threshold=1e300]": r"singular_threshold=1e\+300 is out of range: must be in \(0",
    "simetti.paper[singular_damping=1e200]": r"is out of range: must be in \(0, 1e\+06\]",
    "set_based.exact[max_modes=0]": r"max_modes=0 is out of range: must be in \[1, ",
    "set_based[near_margin=0]": r"near_margin=0.0 is out of range: must be > 0",
    "icat[budget_floor=1.5]": r"budget_floor=1.5 is out of range: must be in \[0, 1\]",
    "icat_dp[hierarchy=3]": r"hierarchy=3 must be a str \(one of \['unified', 'dp'\]\)",
    "sns[velocity_limit=0]": r"velocity_limit=0.0 is out of range",
    "idv[activation=true]": r"activation=True must be a str, not a boolean|must be a str",
    "gradient_projection[vehicle_damping=2]": r"vehicle_damping=2.0 is out of range",
    'gradient_projection[vehicle_objectives="vehicle_motion"]': r"must be a list of strs",
    "weighted_qp.always[base=1]": r"base=1.0 is out of range: must be > 1",
    'weighted_qp.always[inequality_inclusion="sometimes"]': r"choose one of \['always', 'in_b",
    "pink[config_limit_gain=0]": r"config_limit_gain=0.0 is out of range: must be in \(0, 1\]",
    'mink[solver="gurobi"]': r"choose one of \['daqp', 'proxqp', 'osqp', 'clarabel'\]",
}
"""Bad specs (run and perf take the same): expected message."""


@pytest.mark.parametrize("spec", SPECS, ids=list(SPECS))
def test_a_bad_method_spec_is_one_line_in_run_and_perf_and_nothing_runs(
    spec: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code, _, err = _call([*RUN, "--methods", spec, "--out", str(out)], capsys)
    assert code == 2 and re.search(SPECS[spec], _one_line(err)), err
    assert not out.exists()
    if "," not in spec:  # perf splits its --methods at commas outside brackets
        code, _, err = _call(["perf", "--methods", spec, "--json", str(out / "p.json")], capsys)
        assert code == 2 and re.search(SPECS[spec], _one_line(err)), err
        assert not out.exists()


def test_set_and_a_toml_config_give_the_same_lines_for_variants(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = ["--out", str(tmp_path / "out")]
    code, _, err = _call(
        [*RUN, *out, "--set", "methods.hqp_daqp.dampd.last_level_damping=1"], capsys
    )
    assert code == 2 and "did you mean 'hqp_daqp.damped'" in _one_line(err)
    cfg = tmp_path / "c.toml"
    for body, match in {
        '[methods."hqp_daqp.damped"]\nlast_level_damping = -1.0\n': r"-1.0 is out of range",
        '[methods."set_based.min_norm"]\nselection = 3\n': r"selection=3 must be a str",
        '[methods."simetti.paper"]\nsingular_threshold = nan\n': r"must be finite",
        '[methods."hqp_daqp.dampd"]\n': r"did you mean 'hqp_daqp.damped'",
        'methods = ["simetti[eta="]\n': r"unbalanced brackets",
    }.items():
        cfg.write_text('suite = "smoke"\nscenarios = ["smoke_paper"]\n' + body)
        code, _, err = _call(["run", "--config", str(cfg), *out], capsys)
        assert code == 2 and re.search(match, _one_line(err)), (body, err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--methods", ""], r"--methods is empty; name at least one"),
        (["--methods", ",,"], r"--methods is empty"),
        (["--methods", "simetti,simetti"], r"'simetti' is selected twice"),
        (["--methods", 'simetti[singular_threshold=0.2, row_scaling="none"],nosuch'], "'nosuch'"),
        (["--sections", "cost", "--methods", "nosuch"], r"'nosuch' is not a method; available"),
        (["--sections", "cost", "--methods", "icat[eta=-1]"], r"eta=-1.0 is out of range"),
    ],
)
def test_perf_methods_are_checked_before_anything_is_timed(
    argv: list[str], match: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _call(["perf", *argv, "--json", str(tmp_path / "p.json")], capsys)
    assert code == 2 and re.search(match, _one_line(err)), err
    assert out == "" and not (tmp_path / "p.json").exists()


def test_perf_keeps_commas_inside_brackets() -> None:
    from bench.perf import split_names

    text = 'simetti[singular_threshold=0.2, row_scaling="none"], weighted_qp[hard_levels=["a",'
    assert split_names(text + ' "b"]],classical,') == [
        'simetti[singular_threshold=0.2, row_scaling="none"]',
        'weighted_qp[hard_levels=["a", "b"]]',
        "classical",
    ]


def test_inline_parameters_override_a_variants_and_the_call_overrides_both() -> None:
    ms = registry.resolve_method('simetti.paper[row_scaling="spectral"]')
    assert ms.user_params["row_scaling"] == "spectral"
    assert ms.user_params["singular_threshold"] == 0.3  # kept from the variant
    ms = registry.resolve_method("cascade_qp.proxsuite.damped[minimum_norm=true]", {})
    assert ms.params["minimum_norm"] is True and ms.params["last_level_damping"] == 1e-3
    ms = registry.resolve_method("hqp_daqp.damped[last_level_damping=0.1]", {"polish": False})
    assert ms.params["last_level_damping"] == 0.1 and ms.params["polish"] is False


# --- action schedules --------------------------------------------------------------------

NEVER = Trigger("never")
BAD_SCHEDULES = {
    "kind-unknown": (lambda: Trigger("soon"), r"not one of \['time', 'elapsed', 'below', 'nev"),
    "kind-int": (lambda: Trigger(3), r"trigger kind 3 is not one of"),
    "time-str": (lambda: Trigger("time", "5"), r"trigger 'time': value must be a number"),
    "time-bool": (lambda: Trigger("time", True), r"value must be a number, got True"),
    "time-none": (lambda: Trigger("time", None), r"value must be a number, got None"),
    "time-nan": (lambda: Trigger("time", math.nan), r"value must be >= 0 \[s\], got nan"),
    "time-inf": (lambda: Trigger("time", math.inf), r"value must be >= 0 \[s\], got inf"),
    "elapsed-neg": (lambda: Trigger("elapsed", -0.1), r"value must be >= 0"),
    "below-empty": (lambda: Trigger("below"), r"needs at least one"),
    "below-thr-str": (lambda: Trigger("below", below=(("x", "0.1"),)), r"threshold must be a nu"),
    "below-thr-nan": (lambda: Trigger("below", below=(("x", math.nan),)), r"must be > 0, got nan"),
    "below-thr-0": (lambda: Trigger("below", below=(("x", 0.0),)), r"threshold must be > 0"),
    "below-flat": (lambda: Trigger("below", below=("x",)), r"'x' is not an \(objective, thr"),
    "below-triple": (lambda: Trigger("below", below=(("x", 1, 2),)), r"is not an \(objective"),
    "below-dict": (lambda: Trigger("below", below={"x": 0.1}), r"expected \(objective, thresh"),
    "below-twice": (lambda: Trigger("below", below=(("x", 1), ("x", 2))), r"\['x'\] named twice"),
    "time-with-below": (lambda: Trigger("time", 1.0, below=(("x", 1),)), r"takes no 'below'"),
    "never-with-value": (lambda: Trigger("never", 5.0), r"'never' takes no value"),
    "timeout-str": (lambda: Action("a", ("x",), NEVER, timeout="5"), r"timeout must be a numb"),
    "timeout-nan": (lambda: Action("a", ("x",), NEVER, timeout=math.nan), r"timeout must be >"),
    "timeout-neg": (lambda: Action("a", ("x",), NEVER, timeout=-1.0), r"timeout must be > 0"),
    "name-empty": (lambda: Action("", ("x",), NEVER), r"action name must be non-empty text"),
    "levels-str": (lambda: Action("a", "x", NEVER), r"levels must be a list of names"),
    "levels-twice": (lambda: Action("a", ("x", "x"), NEVER), r"\['x'\] named twice"),
    "levels-int": (lambda: Action("a", (3,), NEVER), r"\[3\] are not names"),
    "done-str": (lambda: Action("a", ("x",), "never"), r"done must be a Trigger"),
    "empty": (lambda: ActionSchedule(()), r"at least one action"),
    "not-actions": (lambda: ActionSchedule(("a",)), r"actions must be Action objects"),
    "twice": (
        lambda: ActionSchedule((Action("a", (), NEVER), Action("a", (), NEVER))),
        r"duplicate action names \['a'\]",
    ),
    "gain-str": (lambda: ActionSchedule((Action("a", (), NEVER),), vehicle_gain="x"), r"numb"),
    "target-str": (lambda: ActionSchedule((Action("a", (), NEVER),), {"t": "abc"}), r"3 finite"),
    "target-list": (lambda: ActionSchedule((Action("a", (), NEVER),), [("t", 0)]), r"map names"),
}
"""Bad triggers, actions and schedules: expected message."""


@pytest.mark.parametrize("case", BAD_SCHEDULES, ids=list(BAD_SCHEDULES))
def test_a_bad_schedule_is_an_action_error_naming_the_fault(case: str) -> None:
    make, match = BAD_SCHEDULES[case]
    with pytest.raises(ActionError, match=match):
        make()


def test_the_transitions_mission_and_numpy_numbers_still_pass() -> None:
    import numpy as np

    from scenarios.catalog import transition_mission

    assert len(transition_mission().actions) == 3
    t = Trigger("below", below=(("x", np.float64(0.1)),))
    assert Action("a", ["x"], Trigger("elapsed", np.int64(2)), timeout=math.inf).levels == ("x",)
    assert t.below == (("x", 0.1),)


# --- the speed table -----------------------------------------------------------------------

PERF_FILES = {
    "missing": (None, r"cannot read .*No such file"),
    "empty": (b"", r"cannot read .*Expecting value"),
    "truncated": (b'{"methods": [{"na', r"cannot read"),
    "list": (b"[]", r"holds list, not an object with \['methods', 'stack', 'world', 'run'\]"),
    "no-section": (b'{"speed": 1}', r"has none of the sections \['methods'"),
    "methods-int": (b'{"methods": 3}', r"methods is int, expected a list of objects"),
    "row-int": (b'{"methods": [3]}', r"methods\[0\] is int, expected an object"),
    "row-keys": (b'{"methods": [{"name": "x"}]}', r"methods\[0\] lacks \['median_us', 'p99_us'"),
    "row-str": (
        b'{"methods": [{"name": "x", "median_us": "1", "p99_us": 1, "ratio_to_reference": 1}]}',
        r"\['median_us'\] must be numbers, got \['1'\]",
    ),
    "stack-keys": (b'{"stack": {"median_us": 1}}', r"stack lacks \['p99_us'\]"),
    "run-keys": (b'{"run": {"wall_s": 1}}', r"run lacks \['scenario', 'method', 'world_s'"),
}


@pytest.mark.parametrize("case", PERF_FILES, ids=list(PERF_FILES))
def test_a_bad_perf_json_is_one_line_with_exit_code_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, match = PERF_FILES[case]
    path = tmp_path / "perf.json"
    if data is not None:
        path.write_bytes(data)
    assert st.main([str(path)]) == 2
    res = capsys.readouterr()
    assert res.out == "" and re.search(match, _one_line(res.err)), res.err


def test_the_speed_table_takes_one_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert st.main(["a.json", "b.json"]) == 2
    assert "takes one perf.json file" in _one_line(capsys.readouterr().err)


# --- findings and the report on partial or older folders ---------------------------------


def _row(**k: object) -> dict[str, object]:
    return {"suite": "continuity", "method": "m", "status": "ok", "seed": 0, **k}


def _cont(**k: object) -> pd.DataFrame:
    rows = [_row(scenario=f"continuity_{r}hz", control_rate=float(r), **k) for r in (50, 200)]
    return pd.DataFrame(rows)


FINDINGS = {
    "one-method": (pd.DataFrame([_row(suite="paper", scenario="paper_sim", success=True)]), "1 of"),
    "no-jump-column": (_cont(), ""),
    "anatomy-dict": (_cont(max_jump_qdot=1.0, jump_anatomy='{"a": 1}'), "no anatomy recorded"),
    "anatomy-keys": (_cont(max_jump_qdot=1.0, jump_anatomy='[{"x": 1}]'), "no anatomy record"),
    "anatomy-int": (_cont(max_jump_qdot=1.0, jump_anatomy="[3]"), "no anatomy recorded"),
    "anatomy-str": (_cont(max_jump_qdot=1.0, jump_anatomy="[{"), "no anatomy recorded"),
    "all-failed": (
        pd.DataFrame([_row(suite="paper", scenario="pool", status="failed", success=math.nan)]),
        "0 of 1",
    ),
    "no-status": (pd.DataFrame([{"method": "m", "scenario": "paper_sim"}]), ""),
    "success-text": (pd.DataFrame([_row(suite="paper", scenario="pool", success="yes")]), "0 of"),
}


@pytest.mark.parametrize("case", FINDINGS, ids=list(FINDINGS))
def test_findings_on_partial_tables_are_written_not_raised(case: str, tmp_path: Path) -> None:
    table, expect = FINDINGS[case]
    text = findings_section(table, tmp_path, {})
    assert expect in text
    assert (text == "") == (expect == "")


NEWER = ("action_", "switch_step_", "initial_step_qdot", "jump_anatomy", "lipschitz", "fidelity")
NEWER += ("control_rate", "max_jump_qdot_", "ticks/", "viol_initial/", "solve_cpu", "harness")


OLDER_RUNS = (
    *(f"paper__paper_sim__{m}__seed0.json" for m in ("simetti", "classical", "pink")),
    *(f"continuity__continuity_{r}hz__simetti__seed0.json" for r in (50, 200)),
    "transitions__transitions__simetti__seed0.json",
)
"""Committed runs the older folder is made of: paper, continuity and transitions rows."""


def _older_folder(tmp: Path) -> Path:
    """Committed runs with the newer columns removed, and a corrupt results table."""
    src = ROOT / "results"
    out = tmp / "older"
    (out / "runs").mkdir(parents=True)
    for name in ("meta.json", "sweep.json"):
        shutil.copy(src / name, out / name)
    for f in OLDER_RUNS:
        rec = json.loads((src / "runs" / f).read_text())
        rec = {k: v for k, v in rec.items() if not k.startswith(NEWER)}
        (out / "runs" / f).write_text(json.dumps(rec))
    (out / "results.csv").write_bytes(b"garbage,\n\x00\x01")
    (out / "results.parquet").write_bytes(b"PAR1 not parquet")
    return out


def test_report_on_a_folder_without_the_newer_columns_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    if not all((ROOT / "results" / "runs" / f).exists() for f in OLDER_RUNS):
        pytest.skip("no committed results")
    folder = _older_folder(tmp_path)
    monkeypatch.setattr("bench.report.make_figures", _no_figures)
    code, out, err = _call(["report", str(folder)], capsys)
    assert code == 0, err
    assert "Traceback" not in err and "wrote" in out
    text = (folder / "report.md").read_text()
    assert "## Summary scores" in text and "## Known limitations" in text
    assert "warning: report section" not in err  # every section copes with the older rows
    assert len(pd.read_csv(folder / "results.csv")) == len(OLDER_RUNS)  # rebuilt


def test_a_report_section_that_fails_is_left_out_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    if not all((ROOT / "results" / "runs" / f).exists() for f in OLDER_RUNS):
        pytest.skip("no committed results")
    folder = _older_folder(tmp_path)

    def broken(root: Path, table: pd.DataFrame) -> str:
        return str(table["action_time/grasp"])

    sections = {**registry.report_sections(), "needs_actions": broken}
    monkeypatch.setattr(registry, "report_sections", lambda: sections)
    monkeypatch.setattr("bench.report.make_figures", _no_figures)
    code, _, err = _call(["report", str(folder)], capsys)
    assert code == 0, err
    assert re.search(r"warning: report section 'needs_actions' left out: KeyError", err), err
    text = (folder / "report.md").read_text()
    assert "_Section 'needs_actions' left out" in text and "## Summary scores" in text


def _no_figures(root: Path, table: pd.DataFrame, figures: str = "paper") -> dict[str, object]:
    return {"paper": {}, "compare": {}, "violation_vs_jump": "figures/none.png"}


def test_the_commands_give_one_line_from_a_fresh_interpreter(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    bad = tmp_path / "perf.json"
    bad.write_text("[]")
    for argv, match in (
        (["bench.speed_table", str(bad)], r"holds list, not an object"),
        (["bench", *RUN, "--methods", "hqp_daqp.dampd", "--out", str(tmp_path / "o")], "mean"),
    ):
        res = subprocess.run(
            [sys.executable, "-m", *argv], capture_output=True, text=True, env=env, timeout=60
        )
        assert res.returncode == 2 and re.search(match, _one_line(res.stderr)), res.stderr
    assert not (tmp_path / "o").exists()
