"""`python -m bench warm`: kernel groups, failures named, bad options in one line."""

from __future__ import annotations

import pytest

from bench import cli, registry, warm


def test_methods_sharing_kernel_modules_are_grouped_and_kernel_free_methods_left_out() -> None:
    registry.discover()
    groups = warm.kernel_groups(registry.method_names())
    where = {name: i for i, g in enumerate(groups) for name in g}
    assert where["set_based"] == where["idv"] == where["sns"]  # methods.set_based._kernels
    assert where["simetti"] == where["simetti_dp"] == where["simetti.paper"]
    assert where["icat"] == where["icat_dp"]
    assert where["classical"] == where["gradient_projection.numpy"] != where["simetti"]
    assert where["gradient_projection"] == where["gradient_projection.numpy"]
    assert where["hqp_daqp"] != where["simetti"]
    for kernel_free in ("weighted_qp", "pink", "mink"):
        assert kernel_free not in where
    assert warm._kernel_modules(registry.resolve_method("idv").cls()) >= {
        "methods.set_based._kernels"
    }  # idv imports its kernel inside a function: found from the source
    # the certificate's kernels, bound as a module (``certify_kernels as ck``) in verify.py,
    # count for the exact methods' group: the longest compile starts early
    assert warm._kernel_modules(registry.resolve_method("hqp_daqp").cls()) == {
        "methods.hqp.kernels",
        "methods.hqp.certify_kernels",
    }
    assert where["hqp_daqp"] == where["cascade_qp.osqp"] < where["simetti"]
    sizes = [
        warm._size(frozenset(warm._kernel_modules(registry.resolve_method(g[0]).cls())))
        for g in groups
    ]
    assert sizes == sorted(sizes, reverse=True)


def test_a_method_that_fails_is_named_and_the_group_goes_on() -> None:
    group, secs, failures = warm._warm(("simetti", "simetti[shape=-3]"))
    assert group == ("simetti", "simetti[shape=-3]") and secs >= 0.0
    assert len(failures) == 1 and failures[0].startswith("simetti[shape=-3]: ")


def test_warm_compiles_a_group_in_a_worker_process_and_reports_each(capsys) -> None:
    lines: list[str] = []
    assert warm.warm(["simetti"], workers=1, out=lines.append) == 0
    assert lines[0].startswith("warm: compiling the kernels of 1 methods in 1 groups")
    assert any(line.endswith("simetti") for line in lines)
    assert any(line.endswith("(objective kernel)") for line in lines)
    assert lines[-1].endswith("0 failure(s)")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["warm", "--workers", "0"], "--workers"),
        (["warm", "--methods", "simeti"], "simetti"),
        (["warm", "--bogus"], "unrecognized arguments"),
    ],
)
def test_bad_options_are_one_line_and_exit_code_2(argv, needle, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        code = cli.main(argv)
        raise SystemExit(code)
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2
    assert len(err.splitlines()) == 1 and needle in err


def _die(group):
    import os

    os._exit(3)


def test_a_compile_process_that_dies_is_named_and_the_command_ends(monkeypatch) -> None:
    monkeypatch.setattr(warm, "_warm", _die)  # the forked processes inherit the patch
    lines: list[str] = []
    assert warm.warm(["simetti"], workers=1, out=lines.append) == 1
    failed = [line for line in lines if line.startswith("warm: failed: ")]
    assert failed and all("the compile process died" in line for line in failed)
    assert lines[-1].startswith("warm: done in ")
