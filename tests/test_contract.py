"""The contract rejects malformed objectives and stacks with clear errors."""

import numpy as np
import pytest

from bench.contract import Command, ContractError, Level, Objective, Stack
from bench.testing import LevelSpec, paper_like_specs, random_stack


def _obj(**kw):
    base = dict(name="o", kind="lower", value=[0.1], jacobian=np.ones((1, 11)), bound=0.0, band=0.1)
    base.update(kw)
    return Objective(**base)


def test_objective_rejects_unknown_kind_and_lists_valid_ones():
    with pytest.raises(ContractError, match="equality"):
        _obj(kind="bigger")


def test_objective_rejects_mismatched_jacobian_rows():
    with pytest.raises(ContractError, match="jacobian shape"):
        _obj(value=[0.1, 0.2], kind="equality", band=0.0)


def test_inequality_needs_positive_band():
    with pytest.raises(ContractError, match="band"):
        _obj(band=0.0)


def test_stack_rejects_nan_and_names_the_objective():
    bad = _obj(name="bad", jacobian=np.full((1, 11), np.nan))
    with pytest.raises(ContractError, match="bad"):
        Stack(levels=(Level("L", (bad,)),), n_arm=7, n_vehicle=4, dt=0.01)


def test_stack_rejects_wrong_column_count():
    o = _obj(jacobian=np.ones((1, 10)))
    with pytest.raises(ContractError, match="columns"):
        Stack(levels=(Level("L", (o,)),), n_arm=7, n_vehicle=4, dt=0.01)


def test_stack_rejects_nonpositive_dt():
    with pytest.raises(ContractError, match="dt"):
        Stack(levels=(Level("L", (_obj(),)),), n_arm=7, n_vehicle=4, dt=0.0)


def test_random_stack_has_requested_sizes_and_ranks():
    rng = np.random.default_rng(0)
    specs = [LevelSpec(rows=4, rank=2), LevelSpec(rows=3, kind="mixed", conflict_with=0)]
    st = random_stack(rng, specs)
    assert [lv.m for lv in st.levels] == [4, 3]
    assert np.linalg.matrix_rank(st.levels[0].jacobian) == 2
    # a conflicting level lies in the row space of the level it conflicts with
    both = np.vstack([st.levels[0].jacobian, st.levels[1].jacobian])
    assert np.linalg.matrix_rank(both) == 2
    assert len(random_stack(rng, paper_like_specs()).levels) == 10


def test_command_check_turns_nan_into_failure():
    st = random_stack(np.random.default_rng(1), [LevelSpec(rows=2)])
    cmd = Command(qdot=np.full(7, np.nan), v=np.zeros(4)).check(st)
    assert not cmd.ok and "non-finite" in cmd.reason
