"""Physical plausibility of a running World: what makes a simulated run meaningless.

A run is unsound from the first tick at which any of these happens (the reason is kept;
later ticks report the same one):

1. MuJoCo raised a warning (``data.warning`` counters, by kind: ``mjWARN_BADCTRL`` for a
   huge or non-finite control, ``mjWARN_BADQACC`` when it resets an unstable simulation,
   ``mjWARN_CNSTRFULL`` ... since the last :meth:`World.reset`);
2. MuJoCo reset the simulation (its clock ``data.time`` went back; it does so after a bad
   position, velocity or acceleration);
3. the state is not finite (``qpos`` or ``qvel``);
4. a command exceeded a plausibility bound: a joint rate beyond :data:`MAX_QDOT`, a linear
   vehicle rate beyond :data:`MAX_V_LINEAR` or an angular one beyond :data:`MAX_V_ANGULAR`.

The bounds are ten times the fastest rate the modelled robot could follow: the arm's
joints at 5 rad/s (electric underwater arms move at 0.5-1 rad/s; the servos saturate at
60 N m), the vehicle at 2 m/s and 1 rad/s (the Girona 500 cruises below 1 m/s). A method
that commands more is broken, even when the saturated servos keep the simulation finite.

The monitor only reads MjData (it never calls ``mj_*``); the World owns it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ARM_RATE_LIMIT = 5.0
"""Fastest joint rate the arm could follow [rad/s] (a generous electric-arm figure)."""
VEHICLE_LINEAR_LIMIT = 2.0
"""Fastest linear body rate the vehicle could follow [m/s]."""
VEHICLE_ANGULAR_LIMIT = 1.0
"""Fastest angular body rate the vehicle could follow [rad/s]."""
PLAUSIBILITY_FACTOR = 10.0
"""A command beyond this many times the limits above fails the run."""

MAX_QDOT = PLAUSIBILITY_FACTOR * ARM_RATE_LIMIT
"""Plausibility bound of each commanded joint rate [rad/s] (50)."""
MAX_V_LINEAR = PLAUSIBILITY_FACTOR * VEHICLE_LINEAR_LIMIT
"""Plausibility bound of each commanded linear body rate (surge, sway, heave) [m/s] (20)."""
MAX_V_ANGULAR = PLAUSIBILITY_FACTOR * VEHICLE_ANGULAR_LIMIT
"""Plausibility bound of each commanded angular body rate (roll, pitch, yaw) [rad/s] (10)."""

WARNING_MEANING: dict[str, str] = {
    "mjWARN_INERTIA": "a body with invalid inertia",
    "mjWARN_CONTACTFULL": "too many contacts",
    "mjWARN_CNSTRFULL": "too many constraints",
    "mjWARN_VGEOMFULL": "too many visual geoms",
    "mjWARN_BADQPOS": "bad position: simulation reset",
    "mjWARN_BADQVEL": "bad velocity: simulation reset",
    "mjWARN_BADQACC": "bad acceleration: simulation reset",
    "mjWARN_BADCTRL": "huge or non-finite control, zeroed",
}
"""What each MuJoCo warning kind means for a run."""


class PlausibilityMonitor:
    """Watches one MjData for the failures of the module docstring.

    Args:
        data: the World's MjData (read only).
        physics_dt: MuJoCo time step [s].
        arm_joints: names of the arm joints (for messages).
        vehicle_names: names of the actuated twist components (for messages).
        vehicle_linear: (n_vehicle,) True for the linear components (surge, sway, heave).
    """

    def __init__(
        self,
        data: mujoco.MjData,
        physics_dt: float,
        arm_joints: Sequence[str],
        vehicle_names: Sequence[str],
        vehicle_linear: Sequence[bool],
    ) -> None:
        self._data = data
        self._counts = data.warning.number  # a live view of the counters
        self._qpos, self._qvel = data.qpos, data.qvel  # live views (read every tick)
        self._names = [mujoco.mjtWarning(i).name for i in range(len(self._counts))]
        self._tol = 0.5 * physics_dt
        self._arm = tuple(arm_joints)
        self._vehicle = tuple(vehicle_names)
        lin = np.asarray(vehicle_linear, dtype=bool)
        self._v_bound = [MAX_V_LINEAR if x else MAX_V_ANGULAR for x in lin]
        self._v_unit = ["m/s" if x else "rad/s" for x in lin]
        self.reason = ""

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A copy or unpickled monitor: its live views of ``data`` were copied, make them again."""
        self.__dict__.update(state)
        d = self._data
        self._counts, self._qpos, self._qvel = d.warning.number, d.qpos, d.qvel

    def reset(self) -> None:
        """Forget any failure (after ``mj_resetData``, which clears the counters)."""
        self.reason = ""

    def check_commands(self, time: float, qdot: Array, v: Array) -> None:
        """Record the first command beyond its bound (cheap: two max-abs per tick).

        Args:
            time: simulation time at which the commands are applied [s].
            qdot: (7,) arm joint-rate command [rad/s].
            v: (n_vehicle,) held vehicle command [m/s, rad/s].
        """
        if self.reason:
            return
        q = qdot.tolist()  # a few Python floats: cheaper than numpy reductions
        peak = max(map(abs, q))
        if peak > MAX_QDOT:
            i = [abs(x) for x in q].index(peak)
            self.reason = (
                f"implausible command at t = {time:.3f} s: qdot[{self._arm[i]}] = "
                f"{q[i]:.6g} rad/s, beyond the plausibility bound {MAX_QDOT:g} rad/s"
            )
            return
        for i, (x, bound) in enumerate(zip(v.tolist(), self._v_bound, strict=True)):
            if abs(x) > bound:
                unit = self._v_unit[i]
                self.reason = (
                    f"implausible command at t = {time:.3f} s: v[{self._vehicle[i]}] = "
                    f"{x:.6g} {unit}, beyond the plausibility bound {bound:g} {unit}"
                )
                return

    def check_state(self, expected_time: float) -> str:
        """The failure reason so far ("" while sound), checking the state now.

        Args:
            expected_time: the simulation time MuJoCo's clock should show [s] (physics
                steps since the World's reset times ``physics_dt``).
        """
        if self.reason:
            return self.reason
        d = self._data
        if any(self._counts.tolist()):
            kinds = [
                f"{name} x{int(n)} ({WARNING_MEANING.get(name, 'see the MuJoCo docs')})"
                for name, n in zip(self._names, self._counts, strict=True)
                if n
            ]
            self.reason = f"MuJoCo warnings by t = {expected_time:.3f} s: " + ", ".join(kinds)
        elif abs(d.time - expected_time) > self._tol:
            self.reason = (
                f"MuJoCo reset the simulation: its clock reads {d.time:.3f} s at "
                f"t = {expected_time:.3f} s"
            )
        elif not math.isfinite(float(np.add.reduce(self._qpos) + np.add.reduce(self._qvel))):
            # a NaN or an inf, or values so huge that their sum overflows
            if not np.isfinite(d.qpos).all():
                bad = "non-finite qpos"
            elif not np.isfinite(d.qvel).all():
                bad = "non-finite qvel"
            else:
                bad = "qpos or qvel near overflow"
            self.reason = f"{bad} at t = {expected_time:.3f} s"
        return self.reason
