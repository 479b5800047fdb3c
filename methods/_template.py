"""Template of a method: copy this file to ``methods/<your_method>.py`` and fill it in.

Recipe:

1. ``cp methods/_template.py methods/my_method.py`` (files starting with ``_`` are not
   imported by the registry, so this template itself is never registered).
2. Rename ``TemplateMethod`` and uncomment the ``@register_method`` line with your name,
   family and one-line description (``requires=("somepkg",)`` for optional dependencies).
3. Declare every choice your method makes as a documented keyword argument of ``__init__``
   with a default, and validate it (raise ``ValueError`` listing the valid options).
4. Implement ``solve(stack) -> Command``: pure linear algebra on the Stack (see
   ``bench/contract.py``), ``Command.failure(stack, reason)`` instead of raising on numerical
   failure; put per-tick scalars in ``diagnostics``. Untimed work goes in ``setup``.
5. Run ``pytest tests/test_methods_conformance.py``: it tests every registered method.

What this skeleton does (replace it): one damped least-squares solve of all rows of all
levels stacked, with equality rows driven by ``-gain * (value - bound)`` (eq. 16 with
beta = 1, eqs. 18/43 for zeroed vectors) and inequality rows only when violated (then
``-gain * (value - bound)``, else dropped). It ignores priorities: it is an example of the
plumbing, not a method worth benchmarking.
"""

from __future__ import annotations

import numpy as np

from bench.contract import Command, Method, Stack

# from bench.registry import register_method


# @register_method("my_method", family="my family", description="one line for listings")
class TemplateMethod(Method):
    """Damped least squares of every row at once (a skeleton, no priorities).

    Args:
        damping: lambda^2 added to J J^T [row's unit squared] (default 1e-3), > 0.
    """

    def __init__(self, damping: float = 1e-3) -> None:
        damping = float(damping)
        if not damping > 0.0:
            raise ValueError(f"damping={damping!r} must be > 0")
        self.damping = damping

    def setup(self, stack: Stack) -> None:
        """Untimed preparation (allocate, compile, build solver objects). Nothing here."""

    def solve(self, stack: Stack) -> Command:
        """Stack the rows in force and solve them in the damped least-squares sense."""
        rows = []
        rates = []
        for level in stack.levels:
            for o in level.objectives:
                violated = o.kind == "equality" or o.violation() > 0.0
                if violated:
                    rows.append(o.jacobian)
                    rates.append(-o.gain * (o.value - o.bound))
        if not rows:
            return Command(qdot=np.zeros(stack.n_arm), v=np.zeros(stack.n_vehicle))
        jac = np.vstack(rows)
        rate = np.concatenate(rates)
        if not (np.isfinite(jac).all() and np.isfinite(rate).all()):
            return Command.failure(stack, "template: non-finite rows")
        try:
            gram = jac @ jac.T + self.damping * np.eye(jac.shape[0])
            y = jac.T @ np.linalg.solve(gram, rate)
        except (np.linalg.LinAlgError, ValueError) as exc:
            return Command.failure(stack, f"template: {exc}")
        if not np.isfinite(y).all():
            return Command.failure(stack, "template: non-finite result")
        return Command(qdot=y[: stack.n_arm], v=y[stack.n_arm :])
