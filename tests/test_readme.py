"""The README's commands and tables agree with the code (a documented subset is run)."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _commands(prefix: str) -> list[str]:
    out = []
    for line in README.splitlines():
        line = line.strip()
        if line.startswith(prefix):
            out.append(line.split("#", 1)[0].strip())
    return out


@pytest.mark.slow  # one fresh interpreter per command (make test-slow)
def test_every_list_command_of_the_readme_runs():
    cmds = [c for c in _commands(".venv/bin/python -m bench list") if "|" not in c]
    assert {c.split()[-1] for c in cmds} == {"methods", "scenarios", "suites"}
    for c in cmds:
        argv = [sys.executable, *shlex.split(c)[1:]]
        res = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        assert res.stdout.strip()


@pytest.mark.slow  # end to end through subprocesses (CI: make test-slow)
def test_the_readme_run_and_report_commands_work_on_a_short_smoke_run(tmp_path):
    run = next(c for c in _commands(".venv/bin/python -m bench run --suite smoke"))
    argv = [sys.executable, *shlex.split(run)[1:]]
    i = argv.index("--out")
    argv[i + 1] = str(tmp_path / "try")
    argv += ["--duration", "0.3", "--no-progress"]
    res = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    rep = [sys.executable, "-m", "bench", "report", str(tmp_path / "try")]
    res = subprocess.run(rep, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "try" / "report.md").exists()


def test_methods_table_names_registered_methods():
    from bench.registry import registered, variants

    names = set(re.findall(r"^\| `([a-z_.]+)`", README, flags=re.M))
    methods = {
        n
        for n in names
        if n in registered()
        or n.split(".")[0]
        in {"simetti", "simetti_dp", "classical", "cascade_qp", "hqp_daqp", "weighted_qp"}
    }
    assert {
        "simetti",
        "simetti_dp",
        "classical",
        "cascade_qp.osqp",
        "cascade_qp.cvxpy",
        "hqp_daqp",
        "weighted_qp",
    } <= methods
    for n in methods:
        assert n in registered() or n in variants(), f"README names {n!r}, which is not registered"


def test_scenarios_table_names_registered_scenarios():
    from scenarios.catalog import SCENARIOS

    for name in (
        "paper_sim",
        "pool",
        "harbour",
        "joint_limits",
        "singular",
        "conflict",
        "six_dof",
        "random",
    ):
        assert f"| `{name}` |" in README
        assert name in SCENARIOS


@pytest.mark.parametrize(
    ("row", "field", "column"),
    [
        ("manipulability", "manipulability_min", 1),
        ("elbow angle ψ_M", "elbow_angle_max", 1),
        ("camera centring ξ_M", "camera_centring_max", 1),
        ("camera distance d_M", "camera_distance_max", 1),
        ("camera height h_m", "camera_height_min", 1),
        ("camera height h_M", "camera_height_max", 1),
        ("horizontal attitude φ_m", "horizontal_attitude_max", 1),
        ("manipulability", "manipulability_band", 2),
        ("camera distance d_M", "camera_distance_band", 2),
        ("manipulability", "gain_manipulability", 3),
    ],
)
def test_defaults_table_matches_the_code(row, field, column):
    from scenarios.objectives import ObjectiveParams

    line = next(ln for ln in README.splitlines() if ln.startswith(f"| {row} |"))
    cell = line.split("|")[1 + column].strip()
    assert float(cell) == pytest.approx(getattr(ObjectiveParams(), field)), line


def _adding_a_method_block() -> list[str]:
    sec = README.split("## Adding a method\n", 1)[1].split("\n## ", 1)[0]
    block = sec.split("```sh\n", 1)[1].split("```", 1)[0]
    return [ln.split("   #", 1)[0].strip() for ln in block.strip().splitlines()]


@pytest.mark.slow  # a copy of the project compiles its kernels afresh (make test-slow)
def test_adding_a_method_works_as_the_readme_says(tmp_path):
    """The README's four commands, run literally in a copy of the project."""
    import shutil

    work = tmp_path / "clone"
    shutil.copytree(ROOT, work, ignore=shutil.ignore_patterns(".venv", ".git", "results*", "out"))
    cmds = _adding_a_method_block()
    assert cmds[0].startswith("cp methods/_template.py") and cmds[1].startswith("sed -i")
    for c in cmds[:2]:
        subprocess.run(c, shell=True, check=True, cwd=work)
    listing = subprocess.run(
        [sys.executable, "-m", "bench", "list", "methods"], capture_output=True, text=True, cwd=work
    )
    line = next(ln for ln in listing.stdout.splitlines() if ln.startswith("my_method "))
    assert " yes " in line, line
    run = shlex.split(cmds[3])
    argv = [sys.executable, *run[1:], "--no-progress"]
    argv[argv.index("--out") + 1] = str(tmp_path / "mine")
    res = subprocess.run(argv, capture_output=True, text=True, cwd=work, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    import pandas as pd

    table = pd.read_csv(tmp_path / "mine" / "results.csv")
    assert set(table["method"]) == {"my_method"} and set(table["status"]) == {"ok"}


def test_the_readme_toml_block_is_the_example_file():
    block = README.split("```toml\n# examples/configs/harbour_strong_current.toml\n", 1)
    assert len(block) == 2, "the README shows examples/configs/harbour_strong_current.toml"
    shown = block[1].split("```", 1)[0]
    example = (ROOT / "examples" / "configs" / "harbour_strong_current.toml").read_text()
    assert shown.strip() == example.strip()
