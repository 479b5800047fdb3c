"""The trace recorder's frame equals its definition: one column per key in first-seen
order, NaN where a row lacks the key, pandas' own dtype inference on the recorded values."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from bench.runner import Recorder


def _reference(rows: list[dict]) -> pd.DataFrame:
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    return pd.DataFrame({k: [r.get(k, math.nan) for r in rows] for k in keys})


def _rows(seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    base = [f"c{i}" for i in range(12)]
    rows = []
    for t in range(int(rng.integers(1, 400))):
        row: dict = {"time": t * 0.01, "flag": bool(t % 3), "ns": int(t * 7), "vision": "ok"}
        for k in base:
            row[k] = float(rng.standard_normal())
        if rng.random() < 0.2:  # a fidelity-like group of extra keys on some ticks
            row.update({f"fid/{k}": float(rng.random()) for k in ("a", "b")})
        if rng.random() < 0.05:  # a key seen late, in another position
            row = {"late": True, **row}
        if rng.random() < 0.05:  # a row without some keys
            del row["c3"], row["flag"]
        rows.append(row)
    return rows


@pytest.mark.parametrize("seed", range(12))
def test_frame_equals_the_row_by_row_definition(seed: int) -> None:
    rows = _rows(seed)
    rec = Recorder()
    for r in rows:
        rec.add(r)
    got, want = rec.frame(), _reference(rows)
    assert list(got.columns) == list(want.columns)
    assert (got.dtypes == want.dtypes).all()
    pd.testing.assert_frame_equal(got, want, check_exact=True)


def test_an_empty_recorder_gives_an_empty_time_column() -> None:
    frame = Recorder().frame()
    assert list(frame.columns) == ["time"] and len(frame) == 0
