"""Cascaded QPs after Kanoun, Lamiraux and Wieber (2011): one QP per level, optima frozen.

For each level k = 1..L in priority order, with the level's equality rows ``A y = b``
and rate constraints ``l <= C y <= u`` from :mod:`methods._qp_formulation`::

    min_{y, w}  ||A y - b||^2 + ||w||^2 + eps ||y||^2
    s.t.        l <= C y - w <= u               this level: inequality rows with slacks w
                E y = e                         earlier equality rows at their optimum
                fl <= F y <= fu                 earlier inequality rows, relaxed by their
                                                optimal slacks

then freeze the optimum (:func:`methods._qp_formulation.freeze_level`): the equality rows
at their achieved values (ref plus optimal slack), the inequality bounds widened to include
the achieved ``C y*``. Kanoun's slack formulation keeps every QP feasible by construction
and avoids the degeneracy of accumulating active bounds as equalities. The final y is that
of the last non-empty level. A level without equality rows whose inequality rows the
current y (of an earlier level) already meets is frozen without solving its QP: y attains
its optimum, zero cost, and freezing it gives the same constraints as the QP's answer would
(on the paper's start state this skips 5 of its 10 level QPs). ``eps`` (``regularization``,
default 1e-10) keeps each QP
strictly convex and makes the answer close to minimum-norm where the hierarchy leaves
freedom.

Back-ends, all through the solvers' own APIs:

* ``cascade_qp.proxsuite`` (and its alias ``cascade_qp``): one persistent
  ``proxsuite.proxqp.dense.QP`` per level, re-``init``-ed when its dimensions change and
  otherwise ``update``-d and warm-started from the previous tick's result.
* ``cascade_qp.osqp``: one persistent ``osqp.OSQP`` per level with a dense sparsity
  pattern (explicit zeros), so that a level whose dimensions are unchanged is ``update``-d
  (``Px``, ``Ax``, ``q``, ``l``, ``u``) and warm-started; OSQP is first-order: tolerances 1e-7
  by default, polishing available (off by default, see ``polishing``).
* ``cascade_qp.cvxpy``: the modelling reference; one DPP-compiled cvxpy Problem per level
  and constraint structure, with Parameters for every matrix and vector, solved by Clarabel
  (or another installed conic/QP solver).

Every cascade QP is feasible and bounded by construction, so the solvers' infeasibility
detection is tightened (1e-12) against false reports on degenerate frozen sets; a
warm-started solve that fails is retried cold once. The effort per QP is bounded (the
degenerate frozen sets of conflicting levels made proxsuite spend seconds to minutes on
one QP with 10000 outer and 1500 inner iterations, and fail anyway): proxsuite's warm
attempt gets ``WARM_MAX_ITER`` = 50 outer iterations and a cold solve ``max_iter`` = 1000
outer, ``max_iter_in`` = 100 inner ones (a well-posed level converges in 10-30).

**Minimum-norm step.** After the last level an extra QP ``min ||y||^2`` over the optimal
set of all levels (``minimum_norm=True``) makes y the minimum-norm lexicographic optimum, as
DAQP's final step and the exact pseudo-inverse give. The optimal set is the frozen set
``{E y = e, fl <= F y <= fu}`` of every level, which in closed loop is very degenerate:
the frozen equalities of the end-effector and vehicle levels leave one or two directions
free, and many frozen inequality rows are active at the solver's tolerance (some even
constant on the affine set ``E y = e``). Solved as is, proxsuite reported it primal
infeasible and OSQP ran out of iterations on real ticks of ``smoke_paper`` and
``smoke_harbour`` although the last level's y meets every row. The step is therefore
solved in reduced form:

* the frozen equalities are eliminated: ``y = y_p + N z`` with N an orthonormal basis of
  the null space of E and ``y_p`` the projection of the last level's y onto the row space
  of E, so ``||y||^2 = ||y_p||^2 + ||z||^2`` and the step is ``min ||z||^2`` over
  ``fl - F y_p <= (F N) z <= fu - F y_p`` (no equality left). When E has full rank the
  optimal set is one point and no QP is solved; when no inequality row is left,
  ``z = 0``; with one free direction (the usual case: 10 frozen equality rows of 11
  columns on the paper's stack) the set is an interval and its point nearest to 0 is
  computed exactly, without a solver and without relaxation;
* frozen inequality rows that are constant on the affine set (``||F_i N|| <= 1e-9
  ||F_i||``) are dropped: the last level's y meets them and no z can change them;
* with two or more free directions the QP goes to the back-end with its bounds relaxed by
  ``delta`` = ``min_norm_tolerance`` (default 10 times the back-end's absolute tolerance:
  1e-8 for proxsuite, 1e-6 for OSQP, 1e-8 for cvxpy) [rate units], so that rows active
  at the solver's tolerance cannot make the step infeasible (a frozen row may then be
  violated by up to delta, which moves its level's residual by at most about delta),
  and with a bounded effort (``MIN_NORM_MAX_ITER``).

If the step still fails (solver status, non-finite output, or a result violating the
frozen rows by more than ``10 delta``), y falls back to the last level's solution, which
is already lexicographically optimal up to the regularization eps and only not
minimum-norm in the freedom the hierarchy leaves; ``Command.diagnostics`` then carries
``min_norm_fallback = 1`` (0 otherwise). ``fallback=False`` turns this into a failure.

**Level fallback.** A level QP (with its slacks) is feasible whatever the frozen set, so
a solver status other than solved after the cold retry is a numerical failure of the
solver, not a property of the problem. With ``fallback=True`` (default) the level is then
frozen at the previous level's solution (which meets every earlier frozen row, so the
higher priorities keep their optima; only this level may be suboptimal, which the
harness's priority-fidelity sampling sees) and the cascade goes on; the number of such
levels is ``level_fallbacks`` in ``Command.diagnostics``. What still fails the tick with
``Command.failure``: NaN or absurd entries in the stack (refused before any solve), a
solver raising an exception, a solver reporting success with non-finite numbers, every
level QP of the tick failing (the solver is then broken, not inaccurate), and any
failure with ``fallback=False``.

Run ``python -m methods.cascade_qp`` for the solve times of the QP methods on the
paper-like random stack and on the paper's stack at its start state.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from bench.contract import Array, Command, Method, Stack
from bench.registry import register_method
from methods._checks import check_choice, check_positive, check_positive_int
from methods._qp_formulation import (
    INEQUALITY_BOUNDS,
    INEQUALITY_INCLUSIONS,
    FormulationOptions,
    Frozen,
    LevelTask,
    build_cascade_qp,
    build_tasks,
    find_bad_numbers,
    freeze_level,
)

FAMILY = "cascaded QPs"


WARM_MAX_ITER = 50
"""proxsuite: outer-iteration limit of a warm-started solve before the cold retry."""
MIN_NORM_SLOT = -1
"""Solver-cache slot of the minimum-norm step (levels use their index)."""
MIN_NORM_MAX_ITER = 100
"""Iteration limit of the minimum-norm step's QP (proxsuite outer and inner; OSQP x 20)."""
CONSTANT_ROW_RTOL = 1e-9
"""A frozen row with ``||F_i N|| <= CONSTANT_ROW_RTOL ||F_i||`` is constant on ``E y = e``."""


class _Cascade(Method):
    """Shared driver: build the tasks, solve level by level, freeze each optimum.

    Args:
        inequality_bound: ``"hard"`` (default) or ``"activation"``: the bound b of the rate
            constraint ``J y >= -gamma (sigma - b)`` (lower) / ``<=`` (upper).
        inequality_inclusion: ``"always"`` (default) or ``"in_band"``: which inequality rows
            enter the QPs.
        regularization: eps of ``eps ||y||^2`` in every level's cost (default 1e-10)
            [dimensionless].
        minimum_norm: after the last level, solve ``min ||y||^2`` over the optimal set of
            all levels (default True), so that y is the minimum-norm lexicographic optimum
            (as DAQP's final step and the exact pseudo-inverse give) rather than a point
            picked by the tiny eps, which solver tolerances cannot resolve. Costs one QP
            in reduced form (module docstring).
        fallback: on a numerical failure of a level QP or of the minimum-norm step, go on
            with the previous level's solution and count it in the diagnostics
            (default True; module docstring); False fails the tick instead.
        min_norm_tolerance: relaxation delta of the frozen inequality bounds in the
            minimum-norm step [rate units]; None (default) for 10 times the back-end's
            absolute tolerance.
    """

    def __init__(
        self,
        inequality_bound: str = "hard",
        inequality_inclusion: str = "always",
        regularization: float = 1e-10,
        minimum_norm: bool = True,
        fallback: bool = True,
        min_norm_tolerance: float | None = None,
        **params: Any,
    ) -> None:
        super().__init__(**params)
        for flag, value in (("minimum_norm", minimum_norm), ("fallback", fallback)):
            if not isinstance(value, bool):
                raise ValueError(f"{flag} must be True or False, got {value!r}")
        self.minimum_norm = minimum_norm
        self.fallback = fallback
        self._min_norm_tolerance = (
            None
            if min_norm_tolerance is None
            else check_positive("min_norm_tolerance", min_norm_tolerance, allow_zero=True)
        )
        self._final = False
        check_choice("inequality_bound", inequality_bound, INEQUALITY_BOUNDS)
        check_choice("inequality_inclusion", inequality_inclusion, INEQUALITY_INCLUSIONS)
        self.options = FormulationOptions(inequality_bound, inequality_inclusion)
        self.regularization = check_positive("regularization", regularization, allow_zero=True)

    @property
    def min_norm_tolerance(self) -> float:
        """delta of the minimum-norm step [rate units] (default 10 x the solver tolerance)."""
        if self._min_norm_tolerance is not None:
            return self._min_norm_tolerance
        return 10.0 * self._solver_tolerance()

    def _solver_tolerance(self) -> float:
        """The back-end's absolute tolerance [rate units]."""
        raise NotImplementedError

    def setup(self, stack: Stack) -> None:
        """Create the per-level solver objects on the first stack (untimed)."""
        self.solve(stack)

    def build(self, stack: Stack) -> list[LevelTask]:
        """The level tasks of this stack (inspectable without solving)."""
        return build_tasks(stack, self.options)

    def _solve_level(self, k: int, task: LevelTask, frozen: Frozen) -> tuple[Array | None, str]:
        """Solve level k; return (y, "") or (None, reason)."""
        raise NotImplementedError

    def _call_level(
        self, k: int, task: LevelTask, frozen: Frozen
    ) -> tuple[Array | None, str, bool]:
        """``_solve_level`` guarded: (y, reason, numerical) with numerical False when fatal.

        A solver status other than solved is numerical (the QP is feasible by
        construction); an exception or a non-finite "solution" is fatal.
        """
        try:
            y_k, reason = self._solve_level(k, task, frozen)
        except Exception as exc:  # a solver extension raising must not stop the run
            return None, f"{type(exc).__name__}: {exc}", False
        if y_k is None:
            return None, reason, True
        if not np.isfinite(y_k).all():
            return None, "non-finite solution", False
        return y_k, "", True

    def solve(self, stack: Stack) -> Command:
        try:
            tasks = self.build(stack)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            return Command.failure(stack, f"building the tasks failed: {exc}")
        bad = find_bad_numbers(tasks)
        if bad:
            return Command.failure(stack, bad)
        n = stack.n
        y = np.zeros(n)
        frozen = Frozen.empty(n)
        solved = qp_ok = level_fallbacks = 0
        first_reason = ""
        for k, task in enumerate(tasks):
            if not task.m:
                continue
            if not task.m_eq:
                cy = task.C @ y
                if bool(((cy >= task.l) & (cy <= task.u)).all()):
                    # y already meets every row: it attains the level's optimum (zero
                    # cost) and freezing gives the same constraints; no QP needed
                    frozen = freeze_level(frozen, task, y)
                    solved += 1
                    continue
            y_k, reason, numerical = self._call_level(k, task, frozen)
            if y_k is None:
                if not (numerical and self.fallback):
                    return Command.failure(stack, f"level {k} ({task.name!r}): {reason}")
                # the QP is feasible by construction: a numerical failure of the solver.
                # Freeze the level at the previous level's y (it meets every frozen row)
                level_fallbacks += 1
                first_reason = first_reason or f"level {k} ({task.name!r}): {reason}"
            else:
                y = y_k
                qp_ok += 1
            frozen = freeze_level(frozen, task, y)
            solved += 1
        if level_fallbacks and not qp_ok:
            return Command.failure(stack, f"every level QP failed; first: {first_reason}")
        min_norm_fallback = 0.0
        if self.minimum_norm and solved:
            y_mn, reason, numerical = self._minimum_norm(frozen, y)
            if y_mn is None:
                if not (numerical and self.fallback):
                    return Command.failure(stack, f"minimum-norm step: {reason}")
                min_norm_fallback = 1.0  # y (the last level's) is lexicographically optimal
            else:
                y = y_mn
        return Command.from_y(
            y,
            stack.n_arm,
            {
                "qp_levels": float(solved),
                "level_fallbacks": float(level_fallbacks),
                "min_norm_fallback": min_norm_fallback,
            },
        )

    def _minimum_norm(self, frozen: Frozen, y: Array) -> tuple[Array | None, str, bool]:
        """``min ||y||^2`` over the frozen set, in reduced form (module docstring).

        Args:
            frozen: the frozen optima of every level.
            y: the last level's solution (meets every frozen row).

        Returns:
            (minimum-norm y, "", True), or (None, reason, numerical) with numerical as in
            :meth:`_call_level` (a result violating the frozen rows is numerical).
        """
        red = reduce_frozen(frozen, y)
        N, y_p, G, gl, gu = red.N, red.y_p, red.frozen.F, red.frozen.fl, red.frozen.fu
        m = N.shape[1]
        if not m:
            return y, "", True  # E has full rank: the optimal set is the point y
        if not G.shape[0]:
            return y_p, "", True
        if m == 1:  # one free direction: the optimal set is an interval, solved exactly
            g = G[:, 0]
            lo_g, hi_g = gl / g, gu / g
            lo = float(np.max(np.where(g > 0.0, lo_g, hi_g)))
            hi = float(np.min(np.where(g > 0.0, hi_g, lo_g)))
            if lo > hi:  # a point up to rounding: the last level's y
                return y, "", True
            return y_p + N[:, 0] * min(max(0.0, lo), hi), "", True
        delta = self.min_norm_tolerance
        relaxed = Frozen(red.frozen.E, red.frozen.e, G, gl - delta, gu + delta)
        self._final = True
        try:
            z, reason, numerical = self._call_level(MIN_NORM_SLOT, _empty_task(m), relaxed)
        finally:
            self._final = False
        if z is None:
            return None, reason, numerical
        y_mn = y_p + N @ z
        F, fl, fu = frozen.F, frozen.fl, frozen.fu
        fy = F @ y_mn
        viol = float(max(np.max(fl - fy, initial=0.0), np.max(fy - fu, initial=0.0)))
        if viol > 10.0 * delta + 1e-12:
            return None, f"the result violates the frozen rows by {viol:.3g}", True
        return y_mn, "", True

    def _eps(self) -> float:
        """The regularization of the QP being built: 1 in the minimum-norm step."""
        return 1.0 if self._final else self.regularization


def _empty_task(n: int) -> LevelTask:
    """A level without rows over n variables (the cost of the minimum-norm step)."""
    z = np.zeros(0)
    return LevelTask("minimum_norm", np.zeros((0, n)), z, np.zeros((0, n)), z, z)


class Reduction(NamedTuple):
    """The frozen set in the coordinates z of the affine set ``E y = e``: ``y = y_p + N z``.

    Attributes:
        N: (n, n - r) orthonormal basis of the null space of E (r = its numerical rank).
        y_p: (n,) the point of the affine set closest to 0 (orthogonal to N).
        frozen: the frozen inequalities in z, without equality rows: ``F N`` and the
            bounds minus ``F y_p``, rows constant on the affine set dropped.
    """

    N: Array
    y_p: Array
    frozen: Frozen


def reduce_frozen(frozen: Frozen, y: Array) -> Reduction:
    """Eliminate the frozen equalities of ``frozen`` around y, a point that meets them.

    ``||y_p + N z||^2 = ||y_p||^2 + ||z||^2``, so a cost ``eps ||y||^2`` becomes
    ``eps ||z||^2`` up to a constant. Frozen inequality rows with ``||F_i N|| <=``
    :data:`CONSTANT_ROW_RTOL` ``||F_i||`` are constant on the affine set (y meets them) and
    are dropped: on such rows QP solvers report false infeasibility.
    """
    E, _, F, fl, fu = frozen
    n = y.size
    if E.shape[0]:
        _, S, Vt = np.linalg.svd(E, full_matrices=True)
        r = int(np.sum(S > 1e-10 * S[0])) if S.size and S[0] > 0.0 else 0
        N = Vt[r:].T
        y_p = y - N @ (N.T @ y)
    else:
        N, y_p = np.eye(n), np.zeros(n)
    m = N.shape[1]
    G = F @ N
    fy = F @ y_p
    keep = np.linalg.norm(G, axis=1) > CONSTANT_ROW_RTOL * np.linalg.norm(F, axis=1)
    out = Frozen(np.zeros((0, m)), np.zeros(0), G[keep], fl[keep] - fy[keep], fu[keep] - fy[keep])
    return Reduction(N, y_p, out)


@register_method(
    "cascade_qp.proxsuite",
    family=FAMILY,
    description="Kanoun 2011 cascade of slack QPs, proxsuite dense, warm-started per level",
    requires=("proxsuite",),
)
class CascadeQpProxsuite(_Cascade):
    """Kanoun cascade with persistent warm-started proxsuite dense QPs (module docstring).

    Args:
        inequality_bound, inequality_inclusion, regularization, minimum_norm, fallback,
            min_norm_tolerance: see :class:`_Cascade`.
        eps_abs: proxsuite absolute tolerance (default 1e-9) [rate units].
        eps_rel: proxsuite relative tolerance (default 0).
        max_iter: proxsuite limit of outer (ALM) iterations of a cold solve (default 1000;
            a warm-started solve gets at most ``WARM_MAX_ITER`` = 50 before the cold retry).
            Well-posed level QPs converge in 10-30; the rest are the degenerate frozen sets
            of conflicting levels, where proxsuite took up to minutes per QP with 10000 outer
            and 1500 inner iterations and then fails anyway (module docstring, fallback).
        max_iter_in: proxsuite limit of inner iterations per outer one (default 100).
    """

    def __init__(
        self,
        inequality_bound: str = "hard",
        inequality_inclusion: str = "always",
        regularization: float = 1e-10,
        minimum_norm: bool = True,
        fallback: bool = True,
        min_norm_tolerance: float | None = None,
        eps_abs: float = 1e-9,
        eps_rel: float = 0.0,
        max_iter: int = 1000,
        max_iter_in: int = 100,
        **params: Any,
    ) -> None:
        super().__init__(
            inequality_bound,
            inequality_inclusion,
            regularization,
            minimum_norm,
            fallback,
            min_norm_tolerance,
            **params,
        )
        self.eps_abs = check_positive("eps_abs", eps_abs)
        self.eps_rel = check_positive("eps_rel", eps_rel, allow_zero=True)
        self.max_iter = check_positive_int("max_iter", max_iter)
        self.max_iter_in = check_positive_int("max_iter_in", max_iter_in)
        self._qps: dict[int, tuple[tuple[int, int, int], Any]] = {}

    def reset(self) -> None:
        self._qps.clear()

    def _solver_tolerance(self) -> float:
        return self.eps_abs

    def _solve_level(self, k: int, task: LevelTask, frozen: Frozen) -> tuple[Array | None, str]:
        import proxsuite

        qp = build_cascade_qp(task, frozen, self._eps())
        N, n_eq, n_in = qp.H.shape[0], qp.A.shape[0], qp.C.shape[0]
        A, b = (qp.A, qp.b) if n_eq else (None, None)
        C, lo, up = (qp.C, qp.l, qp.u) if n_in else (None, None, None)
        key = (N, n_eq, n_in)
        entry = self._qps.get(k)
        solver = None
        if entry is not None and entry[0] == key:
            solver = entry[1]
            solver.update(H=qp.H, g=qp.g, A=A, b=b, C=C, l=lo, u=up)
            # a warm start that does not converge quickly will not: cap it, then go cold
            solver.settings.max_iter = min(solver.settings.max_iter, WARM_MAX_ITER)
            solver.solve()
            if solver.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                solver = None  # a warm start from a very different tick can fail: go cold
        if solver is None:
            solver = proxsuite.proxqp.dense.QP(N, n_eq, n_in)
            s = solver.settings
            s.eps_abs = self.eps_abs
            s.eps_rel = self.eps_rel
            s.max_iter = self.max_iter
            s.max_iter_in = self.max_iter_in
            if self._final:  # a refinement with a fallback: bounded effort
                s.max_iter = min(self.max_iter, MIN_NORM_MAX_ITER)
                s.max_iter_in = MIN_NORM_MAX_ITER
            s.verbose = False
            # every cascade QP is feasible and bounded by construction (slacks, eps > 0 or
            # unit slack weights); proxsuite's default infeasibility thresholds (1e-4)
            # report false infeasibility on the degenerate frozen sets of conflicting levels
            s.eps_primal_inf = 1e-12
            s.eps_dual_inf = 1e-12
            s.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            solver.init(qp.H, qp.g, A, b, C, lo, up)
            self._qps[k] = (key, solver)
            solver.solve()
        status = solver.results.info.status
        if status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            self._qps.pop(k, None)
            return None, f"proxsuite status {status.name}"
        return np.array(solver.results.x[: qp.n_y]), ""


@register_method(
    "cascade_qp",
    family=FAMILY,
    description="Kanoun 2011 cascade of slack QPs (alias of cascade_qp.proxsuite)",
    requires=("proxsuite",),
)
class CascadeQp(CascadeQpProxsuite):
    """Alias of :class:`CascadeQpProxsuite`, the default (fastest accurate) back-end."""


def _dense_csc_pattern(
    rows: int, cols: int, upper: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index arrays of a dense (or dense upper-triangular) CSC pattern, zeros explicit.

    Returns:
        (indptr, row index, column index); ``M[row, col]`` is the CSC data of a dense M.
    """
    if upper:
        c = np.repeat(np.arange(cols), np.arange(1, cols + 1))
        r = np.concatenate([np.arange(j + 1) for j in range(cols)])
        indptr = np.concatenate([[0], np.cumsum(np.arange(1, cols + 1))])
    else:
        c = np.repeat(np.arange(cols), rows)
        r = np.tile(np.arange(rows), cols)
        indptr = np.arange(cols + 1) * rows
    return indptr, r, c


@register_method(
    "cascade_qp.osqp",
    family=FAMILY,
    description="Kanoun 2011 cascade of slack QPs, OSQP with persistent updated solvers",
    requires=("osqp", "scipy"),
)
class CascadeQpOsqp(_Cascade):
    """Kanoun cascade with persistent, updated and warm-started OSQP solvers.

    Equality constraints are rows with ``l = u``. A level with no constraint at all gets
    one free dummy row (OSQP needs m >= 1 for an update-able pattern).

    Args:
        inequality_bound, inequality_inclusion, regularization, minimum_norm, fallback,
            min_norm_tolerance: see :class:`_Cascade`.
        eps_abs: OSQP absolute tolerance (default 1e-7).
        eps_rel: OSQP relative tolerance (default 1e-7).
        polishing: OSQP solution polishing (default False). Polishing recovers a
            high-accuracy solution once the active set is identified, but OSQP 1.1.3 prints
            "Polishing not needed ..." to stdout unconditionally whenever no constraint is
            active, which floods a closed-loop run; the tests turn it on.
        max_iter: OSQP iteration limit (default 20000). On the degenerate frozen sets of
            the ``singular`` and ``conflict`` stress scenarios the last level often reaches
            it (first-order method): the level then falls back (module docstring).
    """

    def __init__(
        self,
        inequality_bound: str = "hard",
        inequality_inclusion: str = "always",
        regularization: float = 1e-10,
        minimum_norm: bool = True,
        fallback: bool = True,
        min_norm_tolerance: float | None = None,
        eps_abs: float = 1e-7,
        eps_rel: float = 1e-7,
        polishing: bool = False,
        max_iter: int = 20000,
        **params: Any,
    ) -> None:
        super().__init__(
            inequality_bound,
            inequality_inclusion,
            regularization,
            minimum_norm,
            fallback,
            min_norm_tolerance,
            **params,
        )
        self.eps_abs = check_positive("eps_abs", eps_abs)
        self.eps_rel = check_positive("eps_rel", eps_rel, allow_zero=True)
        if not isinstance(polishing, bool):
            raise ValueError(f"polishing must be True or False, got {polishing!r}")
        self.polishing = polishing
        self.max_iter = check_positive_int("max_iter", max_iter)
        self._solvers: dict[int, tuple[tuple[int, int], Any, tuple[Array, ...]]] = {}

    def reset(self) -> None:
        self._solvers.clear()

    def _solver_tolerance(self) -> float:
        return self.eps_abs

    def _solve_level(self, k: int, task: LevelTask, frozen: Frozen) -> tuple[Array | None, str]:
        import osqp
        import scipy.sparse as sp

        qp = build_cascade_qp(task, frozen, self._eps())
        N = qp.H.shape[0]
        Acon = np.vstack([qp.A, qp.C])
        lo = np.concatenate([qp.b, qp.l])
        up = np.concatenate([qp.b, qp.u])
        if Acon.shape[0] == 0:
            Acon = np.zeros((1, N))
            lo, up = np.array([-math.inf]), np.array([math.inf])
        M = Acon.shape[0]
        key = (N, M)
        entry = self._solvers.get(k)
        res = None
        if entry is not None and entry[0] == key:
            _, solver, (pr, pc, ar, ac) = entry
            solver.update(q=qp.g, l=lo, u=up, Px=qp.H[pr, pc], Ax=Acon[ar, ac])
            res = solver.solve(raise_error=False)
            if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
                res = None  # a warm start from a very different tick can fail: go cold
        if res is None:
            p_ptr, pr, pc = _dense_csc_pattern(N, N, upper=True)
            a_ptr, ar, ac = _dense_csc_pattern(M, N, upper=False)
            P = sp.csc_matrix((qp.H[pr, pc], pr, p_ptr), shape=(N, N))
            Am = sp.csc_matrix((Acon[ar, ac], ar, a_ptr), shape=(M, N))
            solver = osqp.OSQP()
            solver.setup(
                P,
                qp.g,
                Am,
                lo,
                up,
                verbose=False,
                eps_abs=self.eps_abs,
                eps_rel=self.eps_rel,
                polishing=self.polishing,
                max_iter=min(self.max_iter, 20 * MIN_NORM_MAX_ITER)
                if self._final
                else self.max_iter,
                warm_starting=True,
                # feasible and bounded by construction: no false infeasibility reports
                eps_prim_inf=1e-12,
                eps_dual_inf=1e-12,
            )
            self._solvers[k] = (key, solver, (pr, pc, ar, ac))
            res = solver.solve(raise_error=False)
        if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
            self._solvers.pop(k, None)
            return None, f"osqp status {res.info.status!r}"
        return np.array(res.x[: qp.n_y], dtype=float), ""


@register_method(
    "cascade_qp.cvxpy",
    family=FAMILY,
    description="Kanoun 2011 cascade of slack QPs modelled in cvxpy (reference, slow)",
    requires=("cvxpy",),
)
class CascadeQpCvxpy(_Cascade):
    """Kanoun cascade modelled in cvxpy, one DPP Problem per level and structure.

    The structure of a level (its row counts and which bounds are finite) selects a cached
    Problem whose Parameters are then set, so a closed loop compiles each level once.

    Args:
        inequality_bound, inequality_inclusion, regularization, minimum_norm, fallback,
            min_norm_tolerance: see :class:`_Cascade`.
        solver: cvxpy solver name (default ``"CLARABEL"``); must be installed.
        tolerance: the solver's feasibility and gap tolerances (default 1e-9), passed as
            ``tol_feas``, ``tol_gap_abs``, ``tol_gap_rel`` to Clarabel and as ``eps_abs``,
            ``eps_rel`` to OSQP/SCS; other solvers use their defaults.
    """

    def __init__(
        self,
        inequality_bound: str = "hard",
        inequality_inclusion: str = "always",
        regularization: float = 1e-10,
        minimum_norm: bool = True,
        fallback: bool = True,
        min_norm_tolerance: float | None = None,
        solver: str = "CLARABEL",
        tolerance: float = 1e-9,
        **params: Any,
    ) -> None:
        super().__init__(
            inequality_bound,
            inequality_inclusion,
            regularization,
            minimum_norm,
            fallback,
            min_norm_tolerance,
            **params,
        )
        import cvxpy as cp

        self.solver = check_choice("solver", solver, tuple(cp.installed_solvers()))
        self.tolerance = check_positive("tolerance", tolerance)
        self._problems: dict[tuple[Any, ...], tuple[Any, Any, dict[str, Any]]] = {}

    def reset(self) -> None:
        self._problems.clear()

    def _solver_tolerance(self) -> float:
        return self.tolerance

    def _solver_options(self) -> dict[str, float]:
        t = self.tolerance
        if self.solver == "CLARABEL":
            return {"tol_feas": t, "tol_gap_abs": t, "tol_gap_rel": t}
        if self.solver in ("OSQP", "SCS"):
            return {"eps_abs": t, "eps_rel": t}
        return {}

    def _problem(self, k: int, task: LevelTask, frozen: Frozen) -> tuple[Any, Any, dict[str, Any]]:
        import cvxpy as cp

        n = task.A.shape[1]
        fl_fin = tuple(np.isfinite(frozen.fl).tolist())
        fu_fin = tuple(np.isfinite(frozen.fu).tolist())
        l_fin = tuple(np.isfinite(task.l).tolist())
        u_fin = tuple(np.isfinite(task.u).tolist())
        key = (k, self._final, n, task.m_eq, frozen.E.shape[0], fl_fin, fu_fin, l_fin, u_fin)
        if key in self._problems:
            return self._problems[key]
        y = cp.Variable(n)
        par: dict[str, Any] = {}
        cost = self._eps() * cp.sum_squares(y)
        if task.m_eq:
            par["A"] = cp.Parameter((task.m_eq, n))
            par["b"] = cp.Parameter(task.m_eq)
            cost = cost + cp.sum_squares(par["A"] @ y - par["b"])
        cons = []
        if frozen.E.shape[0]:
            par["E"] = cp.Parameter(frozen.E.shape)
            par["e"] = cp.Parameter(frozen.E.shape[0])
            cons.append(par["E"] @ y == par["e"])
        for name, fin, sign in (("fl", fl_fin, 1), ("fu", fu_fin, -1)):
            cnt = sum(fin)
            if cnt:
                par["F" + name] = cp.Parameter((cnt, n))
                par[name] = cp.Parameter(cnt)
                expr = par["F" + name] @ y
                cons.append(expr >= par[name] if sign > 0 else expr <= par[name])
        if task.m_in:
            w = cp.Variable(task.m_in)
            cost = cost + cp.sum_squares(w)
            for name, fin, sign in (("l", l_fin, 1), ("u", u_fin, -1)):
                idx = [i for i, f in enumerate(fin) if f]
                if idx:
                    par["C" + name] = cp.Parameter((len(idx), n))
                    par[name] = cp.Parameter(len(idx))
                    expr = par["C" + name] @ y - w[idx]
                    cons.append(expr >= par[name] if sign > 0 else expr <= par[name])
        prob = cp.Problem(cp.Minimize(cost), cons)
        self._problems[key] = (prob, y, par)
        return prob, y, par

    def _solve_level(self, k: int, task: LevelTask, frozen: Frozen) -> tuple[Array | None, str]:
        import cvxpy as cp

        prob, y, par = self._problem(k, task, frozen)
        values: dict[str, Array] = {
            "A": task.A,
            "b": task.b,
            "E": frozen.E,
            "e": frozen.e,
        }
        fl_fin, fu_fin = np.isfinite(frozen.fl), np.isfinite(frozen.fu)
        values |= {"Ffl": frozen.F[fl_fin], "fl": frozen.fl[fl_fin]}
        values |= {"Ffu": frozen.F[fu_fin], "fu": frozen.fu[fu_fin]}
        l_fin, u_fin = np.isfinite(task.l), np.isfinite(task.u)
        values |= {"Cl": task.C[l_fin], "l": task.l[l_fin], "Cu": task.C[u_fin], "u": task.u[u_fin]}
        for name, p in par.items():
            p.value = values[name]
        try:
            prob.solve(solver=self.solver, **self._solver_options())
        except cp.error.SolverError as exc:
            return None, f"cvxpy/{self.solver}: {exc}"
        if prob.status != cp.OPTIMAL or y.value is None:
            return None, f"cvxpy/{self.solver} status {prob.status}"
        return np.asarray(y.value, dtype=float), ""


def paper_start_stack() -> Stack:
    """The Stack of the paper's scenario (``paper_sim``, seed 0) at its start state."""
    from scenarios.catalog import build_configs, get_scenario
    from scenarios.priorities import StackBuilder
    from scenarios.robot import RobotKinematics
    from scenarios.world import World

    wcfg, params, prio = build_configs(get_scenario("paper_sim"), 0)
    world = World(wcfg, seed=0)
    builder = StackBuilder(RobotKinematics(wcfg.variant), params, prio)
    return builder.build(
        world.estimate(),
        dt=world.arm_dt,
        vehicle_tick=True,
        v_held=np.zeros(world.n_vehicle),
        time=0.0,
    )


def compute_solve_times(
    names: tuple[str, ...] = (
        "hqp_daqp",
        "cascade_qp.proxsuite",
        "cascade_qp.osqp",
        "weighted_qp",
    ),
    repeats: int = 300,
    seed: int = 0,
    stack: Stack | None = None,
) -> dict[str, tuple[float, float]]:
    """Median and 99th-percentile solve time [s] of each method on one stack.

    The methods are timed interleaved (one solve of each per round) in this process, after
    an untimed ``setup``, on ``stack`` (default: the paper-like random stack
    ``random_stack(np.random.default_rng(seed), paper_like_specs())``).
    """
    import time

    from bench.registry import make_method
    from bench.testing import paper_like_specs, random_stack

    if stack is None:
        stack = random_stack(np.random.default_rng(seed), paper_like_specs())
    methods = {name: make_method(name) for name in names}
    for m in methods.values():
        m.setup(stack)
    times: dict[str, list[float]] = {name: [] for name in names}
    for _ in range(repeats):
        for name, m in methods.items():
            t0 = time.perf_counter()
            cmd = m.solve(stack)
            times[name].append(time.perf_counter() - t0)
            if not cmd.ok:
                raise RuntimeError(f"{name} failed on the timing stack: {cmd.reason}")
    return {name: (float(np.median(t)), float(np.percentile(t, 99))) for name, t in times.items()}


if __name__ == "__main__":
    import time as _time

    def _probe() -> float:
        """Calibration: median time of a 13x13 matmul loop [us] (the host's speed drifts)."""
        a = np.ones((13, 13))
        ts = []
        for _ in range(200):
            t0 = _time.perf_counter()
            for _ in range(100):
                a @ a
            ts.append(_time.perf_counter() - t0)
        return float(np.median(ts)) * 1e6 / 100

    from bench.testing import paper_like_specs as _specs
    from bench.testing import random_stack as _random_stack

    _stacks = {
        "paper-like random stack (seed 0)": _random_stack(np.random.default_rng(0), _specs()),
        "paper_sim start state": paper_start_stack(),
    }
    print(f"calibration probe: 13x13 matmul {_probe():.2f} us")
    for _label, _stack in _stacks.items():
        print(f"{_label}:")
        for _name, (_med, _p99) in compute_solve_times(stack=_stack).items():
            print(f"  {_name:24s} median {_med * 1e6:8.1f} us   p99 {_p99 * 1e6:8.1f} us")
