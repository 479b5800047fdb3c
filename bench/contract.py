"""The contract between scenarios and methods: Objective, Level, Stack, Command, Method.

Notation follows Simetti et al. (2014), section 3.3. The system velocity vector is

    y = [qdot (n_arm); v (n_vehicle)]                                   (paper, eq. 14)

with ``qdot`` the arm joint rates [rad/s] and ``v`` the vehicle body twist in the vehicle
frame [m/s, rad/s], restricted to the actuated components (4-DOF vehicle: surge, sway,
heave, yaw; 6-DOF: surge, sway, heave, roll, pitch, yaw).

An :class:`Objective` says what a control objective *is* (its value, Jacobian, bound, band
and gain), never how a method treats it. Each method derives its own formulation
(activation functions, interior points, rate constraints, ...). Validation of shapes and
finiteness lives here, once: scenarios build valid objects or fail loudly, and methods can
trust what they receive.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import chain
from operator import attrgetter
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from bench.params import Param, ParamError, check_params

Array = NDArray[np.float64]
KINDS: tuple[str, ...] = ("equality", "lower", "upper")


class ContractError(ValueError):
    """A Stack, Level, Objective or Command that breaks the contract (shape, NaN, kind)."""


def _as_vector(x: Any, name: str, what: str) -> Array:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ContractError(f"{what} {name!r}: expected a 1-D array, got shape {a.shape}")
    return a


@dataclass(frozen=True, eq=False)
class Objective:
    """One control objective of the paper (section 3.2), as seen at one control tick.

    Attributes:
        name: stable identifier, e.g. ``"manipulability"`` or ``"joint_limit_q4_upper"``.
        kind: ``"equality"`` (drive ``value`` to ``bound``, or to zero for zeroed vectors),
            ``"lower"`` (keep ``value >= bound``) or ``"upper"`` (keep ``value <= bound``).
            A two-sided objective is two objectives, as in the paper (eq. 16).
        value: (m,) array. For scalar objectives (m = 1) the error sigma of eq. (12) in the
            objective's unit; for zeroed vector equalities (eq. 43) the error vector s
            (m = 3 for the end-effector position [m] and attitude [rad] errors,
            m = n_vehicle for the vehicle-motion objective of eq. 45).
        jacobian: (m, n) array with ``d(value)/dt = jacobian @ y``: ``n^T H`` (eq. 15) for
            scalars, ``H`` (eq. 14) for zeroed vectors; n = n_arm + n_vehicle.
        bound: the hard bound of an inequality, or the target of a scalar equality
            (``sigma^o`` of eq. 16); 0 for zeroed vectors. In ``value``'s unit.
        band: width of the activation band [value's unit], > 0 for inequalities: a lower
            objective starts to come into force below ``bound + band``, an upper one above
            ``bound - band`` (the paper's manipulability: bound 0.05, band 0.03). 0 for
            equalities.
        gain: gamma of the reference rate (eq. 16, 18) [1/s], >= 0.
        unit: unit of ``value`` (for reports), e.g. ``"rad"``, ``"m"``, ``"1"``.

    ``value`` and ``jacobian`` are read-only by contract: a builder may hand out views of
    one array per tick (the two limits of a joint share theirs), so a method that needs to
    scale or normalize rows copies them first.
    """

    name: str
    kind: str
    value: Array
    jacobian: Array
    bound: float = 0.0
    band: float = 0.0
    gain: float = 1.0
    unit: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ContractError(
                f"objective {self.name!r}: kind {self.kind!r} is not one of {list(KINDS)}"
            )
        value = _as_vector(self.value, self.name, "objective")
        jac = np.asarray(self.jacobian, dtype=float)
        if jac.ndim == 1:
            jac = jac.reshape(1, -1)
        if jac.ndim != 2 or jac.shape[0] != value.shape[0]:
            raise ContractError(
                f"objective {self.name!r}: jacobian shape {jac.shape} does not match "
                f"value shape {value.shape} (expected ({value.shape[0]}, n))"
            )
        object.__setattr__(self, "value", value)
        object.__setattr__(self, "jacobian", jac)
        for attr in ("bound", "band", "gain"):
            x = float(getattr(self, attr))
            if not math.isfinite(x):
                raise ContractError(f"objective {self.name!r}: {attr} is not finite ({x})")
            object.__setattr__(self, attr, x)
        if self.kind != "equality" and self.band <= 0.0:
            raise ContractError(
                f"objective {self.name!r}: an inequality needs a band > 0, got {self.band}"
            )
        if self.kind != "equality" and value.shape[0] != 1:
            raise ContractError(
                f"objective {self.name!r}: inequalities are scalar (paper, section 3.1), "
                f"got {value.shape[0]} rows"
            )
        if self.gain < 0.0 or self.band < 0.0:
            raise ContractError(f"objective {self.name!r}: gain and band must be >= 0")

    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.value.shape[0])

    @property
    def is_inequality(self) -> bool:
        return self.kind != "equality"

    @property
    def activation_start(self) -> float:
        """Value at which an inequality starts to come into force (bound +- band)."""
        if self.kind == "lower":
            return self.bound + self.band
        if self.kind == "upper":
            return self.bound - self.band
        return self.bound

    def violation(self) -> float:
        """How far the value is past its hard bound [value's unit], 0 when satisfied.

        Equalities report the norm of their error relative to the target.
        """
        if self.kind == "lower":
            return max(0.0, self.bound - float(self.value[0]))
        if self.kind == "upper":
            return max(0.0, float(self.value[0]) - self.bound)
        return float(np.linalg.norm(self.value - self.bound))


@dataclass(frozen=True, eq=False)
class Level:
    """One priority level: one or more objectives of equal priority.

    The paper gives every inequality its own level except the joint limits, whose rows
    (one per joint and end) are mutually decoupled and share one level (section 8).

    Attributes:
        name: level identifier, e.g. ``"joint_limits"``.
        objectives: the objectives of the level, in row order.
    """

    name: str
    objectives: tuple[Objective, ...]

    def __post_init__(self) -> None:
        objs = tuple(self.objectives)
        if not objs:
            raise ContractError(f"level {self.name!r} has no objectives")
        for o in objs:
            if not isinstance(o, Objective):
                raise ContractError(f"level {self.name!r}: {o!r} is not an Objective")
        object.__setattr__(self, "objectives", objs)

    @property
    def m(self) -> int:
        """Number of rows of the level."""
        return sum(o.m for o in self.objectives)

    @property
    def jacobian(self) -> Array:
        """(m, n) stacked Jacobian of the level's objectives."""
        if len(self.objectives) == 1:
            return self.objectives[0].jacobian
        return np.vstack([o.jacobian for o in self.objectives])

    @property
    def value(self) -> Array:
        """(m,) stacked values."""
        if len(self.objectives) == 1:
            return self.objectives[0].value
        return np.concatenate([o.value for o in self.objectives])

    @property
    def is_inequality(self) -> bool:
        """True when every objective of the level is an inequality."""
        return all(o.is_inequality for o in self.objectives)


GATHER_KEY = "_gather"
"""Optional ``Stack.__dict__`` entry of a builder whose values and Jacobians are views of two
buffers: ``(values, rows, {ordering attr: (token, value index, row index)})``; the token
stands for the ordering's fixed structure (``methods.activation.arrays.LayoutCache``)."""

_LEVEL_OBJECTIVES = attrgetter("objectives")
_BASE = attrgetter("base")


@dataclass(frozen=True, eq=False)
class Scene:
    """The robot and its estimated configuration, for methods that rebuild the robot model.

    Most methods use only the objectives. Peer libraries (pink on pinocchio, mink on
    MuJoCo) need the robot file and the configuration to run their own kinematics; a
    scenario that can supply them sets ``Stack.scene``. Everything here is the *estimate*
    the objectives were computed from, in the world frame (NED, z down).

    Attributes:
        model_path: absolute path of the robot MJCF (the same file the world simulates).
        scene_path: absolute path of the MuJoCo scene including it (actuators, floor).
        variant: vehicle variant (``"4dof"`` or ``"6dof"``).
        arm_joints: MJCF names of the arm joints, in the order of ``qdot``.
        ee_site: MJCF site name of the grasp (end-effector) frame.
        vehicle_body: MJCF body name of the vehicle (the free-floating root).
        vehicle_dofs: indices into the body twist (surge, sway, heave, roll, pitch, yaw)
            of the actuated components, in the order of ``v``.
        q_arm: (n_arm,) estimated joint positions [rad].
        vehicle_position: (3,) estimated vehicle position [m].
        vehicle_quat: (4,) estimated vehicle orientation, quaternion (w, x, y, z).
        goal_position: (3,) grasp-frame target position [m].
        goal_rotation: (3, 3) grasp-frame target orientation.
    """

    model_path: str
    scene_path: str
    variant: str
    arm_joints: tuple[str, ...]
    ee_site: str
    vehicle_body: str
    vehicle_dofs: tuple[int, ...]
    q_arm: Array
    vehicle_position: Array
    vehicle_quat: Array
    goal_position: Array
    goal_rotation: Array


@dataclass(frozen=True, eq=False)
class Stack:
    """Everything a method sees at one control tick.

    Attributes:
        levels: the prioritized levels, highest priority first (the centralized list of
            section 4.5 in the paper's scenarios).
        n_arm: number of arm joints (columns ``[0, n_arm)`` of every Jacobian).
        n_vehicle: number of actuated vehicle twist components (columns
            ``[n_arm, n_arm + n_vehicle)``).
        dt: control period of this tick [s] (the arm period, 0.01 s at 100 Hz).
        vehicle_tick: True when the vehicle command computed now is applied (10 Hz in the
            paper); on other ticks the vehicle keeps its held command (section 4.4).
        v_measured: (n_vehicle,) measured vehicle body twist [m/s, rad/s] (navigation).
        v_held: (n_vehicle,) vehicle command currently held by the vehicle controller.
        time: simulation time [s].
        arm_levels: levels of the DP coordinator's arm recursion (eqs. 46-49); None: ``levels``.
        vehicle_levels: levels of its vehicle recursion (eqs. 50-54); None: ``levels``.
        scene: the robot file and estimated configuration (:class:`Scene`), or None when
            the scenario does not supply them.
        in_action: for scenarios with action changes (approach, grasp, retreat), objective
            name -> True when it belongs to the current action; objectives mapped to False
            (leaving or not yet entering) stay only for methods with ``transitions = True``
            (task transitions, iCAT), the others get a Stack without them. None: all in force.
        validate: check shapes and finiteness on construction (default True).
    """

    levels: tuple[Level, ...]
    n_arm: int
    n_vehicle: int
    dt: float
    vehicle_tick: bool = True
    v_measured: Array | None = None
    v_held: Array | None = None
    time: float = 0.0
    arm_levels: tuple[Level, ...] | None = None
    vehicle_levels: tuple[Level, ...] | None = None
    scene: Scene | None = None
    in_action: Mapping[str, bool] | None = None
    validate: bool = field(default=True, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "levels", tuple(self.levels))
        if self.arm_levels is not None:
            object.__setattr__(self, "arm_levels", tuple(self.arm_levels))
        if self.vehicle_levels is not None:
            object.__setattr__(self, "vehicle_levels", tuple(self.vehicle_levels))
        nv = int(self.n_vehicle)
        for attr in ("v_measured", "v_held"):
            x = getattr(self, attr)
            object.__setattr__(
                self, attr, np.zeros(nv) if x is None else np.asarray(x, dtype=float)
            )
        if self.validate:
            self.check()

    @property
    def n(self) -> int:
        """Number of columns of y."""
        return self.n_arm + self.n_vehicle

    def all_levels(self) -> tuple[Level, ...]:
        """Distinct levels of every ordering the Stack carries (computed once)."""
        cached = self.__dict__.get("_all_levels")
        if cached is not None:
            return cached
        # Levels and Objectives compare by identity (eq=False), so dict keys dedupe by id.
        out = tuple(
            dict.fromkeys(chain(self.levels, self.arm_levels or (), self.vehicle_levels or ()))
        )
        object.__setattr__(self, "_all_levels", out)
        return out

    def objectives(self) -> tuple[Objective, ...]:
        """Distinct objectives of every ordering, in first-seen order (computed once)."""
        cached = self.__dict__.get("_objectives")
        if cached is not None:
            return cached
        out = tuple(dict.fromkeys(chain.from_iterable(map(_LEVEL_OBJECTIVES, self.all_levels()))))
        object.__setattr__(self, "_objectives", out)
        return out

    def _all_finite(self, vals: list[Array], jacs: list[Array]) -> bool:
        """Every value, Jacobian, v_measured, v_held entry finite (one buffer: one test)."""
        one = vals and len(set(map(id, map(_BASE, chain(vals, jacs))))) == 1
        if one and self.numbers_pass(vals[0].base):  # dt and shapes passed already
            return True
        vs = [np.asarray(self.v_measured), np.asarray(self.v_held)]
        return bool(
            np.isfinite(np.concatenate(vals + vs)).all() and np.isfinite(np.concatenate(jacs)).all()
        )

    def numbers_pass(self, base: object) -> bool:
        """:meth:`check`'s verdict for a Stack whose shapes passed it before and whose values
        and Jacobians are views of ``base`` (a builder's buffer); False: run :meth:`check`."""
        vm, vh = np.asarray(self.v_measured), np.asarray(self.v_held)
        return (
            0.0 < self.dt < math.inf  # False for NaN
            and vm.shape == vh.shape == (self.n_vehicle,)
            and isinstance(base, np.ndarray)
            and base.dtype == np.float64
            and bool(np.isfinite(base).all())
            and math.isfinite(sum(vm.tolist()) + sum(vh.tolist()))
        )

    def check(self) -> None:
        """Raise ContractError on a wrong shape, a NaN/inf entry or an inconsistent size."""
        if self.n_arm < 0 or self.n_vehicle < 0 or self.n_arm + self.n_vehicle == 0:
            raise ContractError(
                f"stack: n_arm={self.n_arm}, n_vehicle={self.n_vehicle} must be >= 0 "
                "and not both zero"
            )
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ContractError(f"stack: dt must be a positive number of seconds, got {self.dt}")
        if not self.levels:
            raise ContractError("stack: no levels")
        for attr in ("v_measured", "v_held"):
            x = np.asarray(getattr(self, attr))
            if x.shape != (self.n_vehicle,):
                raise ContractError(
                    f"stack: {attr} has shape {x.shape}, expected ({self.n_vehicle},)"
                )
        n = self.n
        objs = self.objectives()
        jacs = [o.jacobian for o in objs]
        vals = [o.value for o in objs]
        if {j.shape[1] for j in jacs} != {n}:
            for o, j in zip(objs, jacs, strict=True):
                if j.shape[1] != n:
                    raise ContractError(
                        f"objective {o.name!r}: jacobian has {j.shape[1]} columns, "
                        f"the stack has n = n_arm + n_vehicle = {n}"
                    )
        if not self._all_finite(vals, jacs):
            bad = [
                o.name
                for o in objs
                if not (np.isfinite(o.value).all() and np.isfinite(o.jacobian).all())
            ]
            where = ", ".join(bad) if bad else "v_measured / v_held"
            raise ContractError(f"stack: non-finite entries in {where}")


@dataclass(frozen=True, eq=False)
class Command:
    """A method's answer at one tick.

    Attributes:
        qdot: (n_arm,) arm joint-rate reference [rad/s].
        v: (n_vehicle,) vehicle body-twist reference [m/s, rad/s]; applied only on vehicle
            ticks (the harness holds it in between).
        ok: False when the method could not produce a valid answer (numerical failure,
            infeasibility); ``qdot`` and ``v`` are then zero.
        reason: why ``ok`` is False (empty when ok).
        diagnostics: per-method scalars, e.g. ``{"alpha/manipulability": 0.3}``; the
            harness records them in the trace (activation histories of the paper's fig. 6).
    """

    qdot: Array
    v: Array
    ok: bool = True
    reason: str = ""
    diagnostics: Mapping[str, float] = field(default_factory=dict)

    @property
    def y(self) -> Array:
        """(n,) stacked [qdot; v]."""
        return np.concatenate([self.qdot, self.v])

    @classmethod
    def from_y(
        cls, y: Array, n_arm: int, diagnostics: Mapping[str, float] | None = None
    ) -> Command:
        """Split a full y into qdot and v."""
        return cls(
            qdot=np.asarray(y[:n_arm], dtype=float).copy(),
            v=np.asarray(y[n_arm:], dtype=float).copy(),
            diagnostics=dict(diagnostics or {}),
        )

    @classmethod
    def failure(cls, stack: Stack, reason: str, **diagnostics: float) -> Command:
        """A zero command with ``ok=False`` and the reason."""
        return cls(
            qdot=np.zeros(stack.n_arm),
            v=np.zeros(stack.n_vehicle),
            ok=False,
            reason=reason,
            diagnostics=dict(diagnostics),
        )

    def check(self, stack: Stack) -> Command:
        """Return self if shapes and values are valid, else a failure Command with why."""
        q = np.asarray(self.qdot)
        v = np.asarray(self.v)
        if q.shape != (stack.n_arm,) or v.shape != (stack.n_vehicle,):
            return Command.failure(
                stack,
                f"command has shapes qdot {q.shape}, v {v.shape}; expected "
                f"({stack.n_arm},), ({stack.n_vehicle},)",
            )
        if self.ok and not (  # float64: Python's test per entry, a third of np.isfinite's
            all(map(math.isfinite, q.tolist() + v.tolist()))
            if q.dtype == v.dtype == np.float64
            else np.isfinite(q).all() and np.isfinite(v).all()
        ):
            return Command.failure(stack, "method returned non-finite velocities")
        return self


class Method:
    """Base class of every method: untimed ``setup``, timed ``solve``.

    Subclasses are registered with :func:`bench.registry.register_method` (in-tree) or
    through the entry-point group ``ineqbench.methods`` (installed packages). A method is
    pure linear algebra on the Stack: it never touches MuJoCo or pinocchio (the peer
    libraries of the ``peers`` family excepted, which read ``Stack.scene``).

    Class attributes:
        name: registry name (set by the registry).
        family: method family, e.g. ``"activation-function recursion"``.
        description: one line for ``python -m bench list methods``.
        requires: importable module names of optional dependencies; when one is missing the
            method is listed as unavailable with the reason.
        centralized: True when one solve computes the whole y at once; False for
            coordinators (DP) that treat arm and vehicle as separate agents.
        tags: selection tags (suites pick methods by tag, e.g. ``compared``).
        perf_target_us: the method's own median solve-time target on the perf Stack [us]
            (``python -m bench perf`` prints it beside the measurement), or None.
        transitions: True when the method handles task transitions itself (it receives
            objectives leaving the current action, flagged in ``Stack.in_action``).
        PARAMS: the declared parameters (:class:`bench.params.Param`), or None for a
            legacy method whose keyword ``__init__`` arguments are its parameters.

    A method with a ``PARAMS`` table receives its validated parameters, defaults filled in,
    as ``self.params`` (a dict) from ``Method.__init__(**params)``.
    """

    name: ClassVar[str] = ""
    family: ClassVar[str] = ""
    description: ClassVar[str] = ""
    requires: ClassVar[tuple[str, ...]] = ()
    centralized: ClassVar[bool] = True
    tags: ClassVar[tuple[str, ...]] = ()
    transitions: ClassVar[bool] = False
    perf_target_us: ClassVar[float | None] = None
    PARAMS: ClassVar[tuple[Param, ...] | None] = None

    def __init__(self, **params: Any) -> None:
        self.params: dict[str, Any] = self.validate_params(params)

    @classmethod
    def validate_params(cls, params: Mapping[str, Any]) -> dict[str, Any]:
        """Check ``params`` against the declared table; return them with defaults.

        Without a ``PARAMS`` table only the names are checked (against the keyword
        parameters of ``__init__``); the constructor checks the values.

        Raises:
            ParamError: unknown name (listing the valid ones) or a bad value.
        """
        where = f"method {cls.name or cls.__name__!r}"
        if cls.PARAMS is not None:
            return check_params(cls.PARAMS, params, where)
        valid = cls.parameter_names()
        unknown = sorted(set(params) - set(valid))
        if unknown and not cls._takes_any_keyword():
            what = f"valid parameters: {list(valid)}" if valid else "it takes no parameters"
            raise ParamError(f"{where}: unknown parameters {unknown}; {what}")
        return dict(params)

    @classmethod
    def _takes_any_keyword(cls) -> bool:
        """A legacy ``__init__(**params)`` that names no parameter: its constructor checks."""
        for klass in cls.__mro__:
            init = klass.__dict__.get("__init__")
            if init is None or klass is Method or klass is object:
                continue
            ps = [p for p in inspect.signature(init).parameters.values() if p.name != "self"]
            if ps and all(p.kind == p.VAR_KEYWORD for p in ps):
                return True
        return False

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Names of the method's parameters (its table, else its ``__init__`` keywords)."""
        if cls.PARAMS is not None:
            return tuple(p.name for p in cls.PARAMS)
        names: dict[str, None] = {}
        for klass in cls.__mro__:
            init = klass.__dict__.get("__init__")
            if init is None or klass is Method or klass is object:
                continue
            for p in inspect.signature(init).parameters.values():
                if p.name != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD):
                    names.setdefault(p.name, None)
        return tuple(names)

    def setup(self, stack: Stack) -> None:
        """Prepare for a run (untimed): allocate, build solver objects, compile.

        Called once with the first Stack of a run; the shapes of later stacks may still
        differ (levels can change size), so ``solve`` must not rely on them.
        """

    def solve(self, stack: Stack) -> Command:
        """Compute the command for this tick (the only timed call).

        Returns ``Command.failure(stack, reason)`` on *numerical* failure (a singular
        system, a solver that did not converge, infeasibility). Any other exception (a
        programming error) propagates: the runner records it as a failed run with its
        traceback's last line, and the conformance tests fail on it.
        """
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class OracleAnswer:
    """The exact lexicographic optimum of a Stack, as a fidelity oracle reports it.

    Attributes:
        y: (n,) the optimal system velocity.
        residuals: (len(stack.levels),) each level's optimal residual (the norm of its
            equality errors and rate-constraint violations, in the formulation's units).
        verified: True only when the answer passed an independent check (KKT conditions
            of every level, or a second solver); an unverified answer is never used as
            exact: the runner counts it and records no fidelity gap for that tick.
        reason: why it is not verified (empty when verified).
    """

    y: Array
    residuals: Array
    verified: bool
    reason: str = ""


class Oracle:
    """Base class of a priority-fidelity oracle (registered with ``register_oracle``).

    ``answer(stack)`` gives the exact lexicographic optimum of ``stack.levels`` with its
    verification; ``residuals(stack, y)`` gives the per-level residual of any ``y`` in the
    same units, so that ``residuals(stack, cmd.y) - answer.residuals`` is the signed
    fidelity gap of a method (a negative gap is a finding about the oracle).
    """

    name: ClassVar[str] = ""
    requires: ClassVar[tuple[str, ...]] = ()

    def answer(self, stack: Stack) -> OracleAnswer:
        raise NotImplementedError

    def residuals(self, stack: Stack, y: Array) -> Array:
        raise NotImplementedError
