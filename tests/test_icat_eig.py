"""The small symmetric eigen-decomposition of the compiled iCAT kernel (tred2 + tql2)
against LAPACK, on matrices harder than a level's: indefinite, rank-deficient, with
repeated and clustered eigenvalues over many orders of magnitude."""

from __future__ import annotations

import numpy as np
import pytest

from methods.icat import kernel as K


def _matrices(rng: np.random.Generator, count: int):
    for trial in range(count):
        m = int(rng.integers(1, K.QL_MAX + 1))
        b = rng.standard_normal((m, m))
        kind = trial % 5
        if kind == 0:  # positive definite (a level's Gram matrix)
            a = b @ b.T
        elif kind == 1:  # indefinite
            a = b + b.T
        elif kind == 2:  # rank-deficient Gram matrix
            c = rng.standard_normal((m, int(rng.integers(0, m + 1))))
            a = c @ c.T
        elif kind == 3:  # repeated eigenvalues (rounded) at scales 1e-8 to 1e2
            q, _ = np.linalg.qr(b)
            ev = np.round(rng.standard_normal(m), 1) * 10.0 ** int(rng.integers(-8, 3))
            a = (q * ev) @ q.T
            a = 0.5 * (a + a.T)
        else:  # already diagonal or tridiagonal, with zeros
            a = np.diag(np.round(rng.standard_normal(m)))
            if m > 1 and trial % 2:
                off = np.round(rng.standard_normal(m - 1)) * (rng.random(m - 1) < 0.5)
                a += np.diag(off, 1) + np.diag(off, -1)
        yield a


def test_eigenpairs_match_lapack_to_rounding():
    worst = 0.0
    for a in _matrices(np.random.default_rng(7), 2500):
        w, v, ok = K._sym_eig_nb(a)
        assert ok
        m = a.shape[0]
        scale = max(float(np.abs(a).max()), 1e-300)
        worst = max(
            worst,
            float(np.abs(np.sort(w) - np.linalg.eigvalsh(a)).max()) / scale,
            float(np.abs((v * w) @ v.T - a).max()) / scale,
            float(np.abs(v.T @ v - np.eye(m)).max()),
        )
    assert worst < 1e-13, worst


def test_zero_and_one_by_one():
    w, v, ok = K._sym_eig_nb(np.zeros((5, 5)))
    assert ok and np.all(w == 0.0)
    np.testing.assert_array_equal(v, np.eye(5))
    w, v, ok = K._sym_eig_nb(np.array([[-3.5]]))
    assert ok and w[0] == -3.5 and v[0, 0] == 1.0


def test_lapack_decides_above_the_size_limit_and_without_convergence(monkeypatch):
    rng = np.random.default_rng(3)
    b = rng.standard_normal((K.QL_MAX + 2, K.QL_MAX + 2))
    a = b @ b.T
    w, _ = K._eigh_nb(a)
    np.testing.assert_array_equal(w, np.linalg.eigh(a)[0])  # LAPACK's ascending order
    # a decomposition that gives up hands the matrix to LAPACK
    monkeypatch.setattr(K, "_sym_eig_nb", lambda x: (np.zeros(len(x)), np.eye(len(x)), False))
    small = a[:4, :4]
    w, _ = K._eigh_nb.py_func(small)
    np.testing.assert_array_equal(w, np.linalg.eigh(small)[0])


@pytest.mark.parametrize("limit", [0, 1])
def test_the_iteration_limit_is_reported(monkeypatch, limit):
    monkeypatch.setattr(K, "QL_ITERATIONS", limit)
    a = np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 1.0], [0.0, 1.0, 2.0]])
    _, _, ok = K._sym_eig_nb.py_func(a)
    assert not ok
