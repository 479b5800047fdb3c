"""What a World's sensors see: the view tests, the sensor samples, estimates, ground truth.

:class:`WorldSensing` is the base class of :class:`scenarios.world.World` that turns the
simulated state into what the controller may know (:class:`~scenarios.state.Estimate`,
through the sensor models of :mod:`scenarios.sensors`) and into ground truth
(:class:`~scenarios.state.TrueState`). The geometric tests are done here: the view cone
and the ``mj_ray`` occlusion test from the camera to the object. The state, stepping and
servos are in :mod:`scenarios.world`, which sets every attribute declared below.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from scenarios.disturbances import SeaCurrent
from scenarios.sensors import Encoders, Navigation, Vision
from scenarios.state import Estimate, TrueState

Array = NDArray[np.float64]


class WorldSensing:
    """Sensing of a World (see the module docstring); set up by ``World.__init__``."""

    model: mujoco.MjModel
    data: mujoco.MjData
    _vehicle_body: int
    _object_body: int
    _camera_site: int
    _ee_site: int
    _arm_qpos: NDArray[np.int64]
    _arm_dof: NDArray[np.int64]
    _cos_half: float
    _geomid: NDArray[np.int32]
    _current: SeaCurrent
    _encoders: Encoders
    _nav: Navigation
    _vision: Vision
    _nav_t: float
    _truth: TrueState | None
    _view_flags: tuple[bool, bool] | None

    if TYPE_CHECKING:

        @property
        def time(self) -> float:
            """Simulation time [s] (World.time)."""

    def _bind_views(self) -> None:
        """Views of the MjData arrays read every tick, made once (``self.data`` lives as
        long as the World; MuJoCo updates these buffers in place): each MjData attribute
        access builds a new array object (about 1 us here), and consecutive indices become
        slices (views, where an index array gathers a copy). The same numbers either way."""
        d = self.data
        self._qpos, self._qvel = d.qpos, d.qvel
        self._v_lin, self._v_ang, self._quat_view = d.qvel[0:3], d.qvel[3:6], d.qpos[3:7]
        self._p_vehicle = d.xpos[self._vehicle_body]
        self._r_vehicle = d.xmat[self._vehicle_body].reshape(3, 3)
        self._p_object = d.xpos[self._object_body]
        self._r_object = d.xmat[self._object_body].reshape(3, 3)
        self._p_camera = d.site_xpos[self._camera_site]
        self._r_camera = d.site_xmat[self._camera_site].reshape(3, 3)
        self._p_ee = d.site_xpos[self._ee_site]
        self._r_ee = d.site_xmat[self._ee_site].reshape(3, 3)
        self._arm_q_ix = consecutive_index(self._arm_qpos)
        self._arm_qdot_ix = consecutive_index(self._arm_dof)
        self._geom_body = self.model.geom_bodyid
        self._wind, self._ctrl = self.model.opt.wind, d.ctrl

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A copy or unpickled World: its views were copied with it, not made of its own
        MjData; make them again."""
        self.__dict__.update(state)
        self._bind_views()

    def _quat(self) -> Array:
        """(4,) the vehicle's attitude quaternion from qpos, normalized (a new array)."""
        q = self._quat_view
        return q / math.sqrt(q.dot(q))  # = np.linalg.norm(q), bit for bit

    def _twist(self) -> Array:
        """(6,) true body twist [u, v, w, p, q, r] of the vehicle (vehicle frame)."""
        out = np.empty(6)
        out[0:3] = self._r_vehicle.T @ self._v_lin
        out[3:6] = self._v_ang
        return out

    def _vehicle_pose(self) -> tuple[Array, Array]:
        return self._p_vehicle, self._r_vehicle

    def _view(self) -> tuple[Array, Array, bool, bool]:
        """True object pose in the camera frame and the view tests.

        Returns:
            (3,) object position and (3, 3) rotation in the camera frame, in_cone (the
            object centre within ``vision.half_angle`` of the optical axis, +z of site
            ``camera``), occluded (``mj_ray`` from the camera to the object centre, hull
            excluded, first hits a geom that is not the object).
        """
        pc, rc = self._p_camera, self._r_camera
        delta = self._p_object - pc
        dist = math.sqrt(delta.dot(delta))  # = np.linalg.norm(delta), bit for bit
        p_co = rc.T @ delta
        r_co = rc.T @ self._r_object
        in_cone = dist > 0.0 and p_co[2] >= self._cos_half * dist
        occluded = False
        if dist > 0.0:
            hit = mujoco.mj_ray(
                self.model, self.data, pc, delta / dist, None, 1, self._vehicle_body, self._geomid
            )
            g = int(self._geomid[0])
            if g >= 0 and 0.0 <= hit < dist:
                occluded = int(self._geom_body[g]) != self._object_body
        return p_co, r_co, bool(in_cone), occluded

    def _restart_sensors(self) -> None:
        """Fresh samples after a reset; the vision prior is the true relative pose."""
        p, r = self._vehicle_pose()
        p_vo, r_vo = self._true_object_in_vehicle()
        self._vision.set_prior(p_vo, r_vo, p, r)
        self._truth = None
        self._nav_t = self.time
        self._sample_sensors(True, True, True)

    def _true_object_in_vehicle(self) -> tuple[Array, Array]:
        p, r = self._vehicle_pose()
        return r.T @ (self._p_object - p), r.T @ self._r_object

    def _sample_sensors(self, encoders: bool, nav: bool, vision: bool) -> None:
        """Sample the sensors due now; called after every change of the state (reset, set
        state, step), so the view tests of a vision sample also serve :meth:`truth`."""
        self._view_flags = None
        if encoders:
            self._encoders.sample(self._qpos[self._arm_q_ix])
        if nav or vision:
            p, r = self._vehicle_pose()
        if nav:
            t = self.time
            self._vision.propagate(p, r, self._nav.v_noise, t - self._nav_t)
            self._nav_t = t
            self._nav.sample(p, r, self._quat(), self._twist())
        if vision:
            p_co, r_co, in_cone, occluded = self._view()
            self._view_flags = (in_cone, occluded)
            self._vision.sample(self.time, p_co, r_co, in_cone, occluded, p, r)

    def estimate(self) -> Estimate:
        """What the sensors say now (held samples; see :mod:`scenarios.sensors`)."""
        p_vo, r_vo = self._vision.object_pose()
        return Estimate(
            time=self.time,
            q=self._encoders.q.copy(),
            vehicle_position=self._nav.position.copy(),
            vehicle_quat=self._nav.quat.copy(),
            v=self._nav.v.copy(),
            object_position=p_vo,
            object_rotation=r_vo,
            vision=self._vision.status,
            vision_age=self._vision.age(self.time),
        )

    def true_estimate(self) -> Estimate:
        """An Estimate from ground truth, without noise, holds or losses.

        ``vision`` is ``"ok"`` when the object is in the cone and unoccluded, else
        ``"outside"`` or ``"occluded"`` (geometry only; ``vision_age`` is 0).
        """
        t = self.truth()
        p, r = self._vehicle_pose()
        status = (
            "ok" if (t.in_cone and not t.occluded) else ("outside" if not t.in_cone else "occluded")
        )
        return Estimate(
            time=t.time,
            q=t.q,
            vehicle_position=t.vehicle_position,
            vehicle_quat=t.vehicle_quat,
            v=t.v,
            object_position=r.T @ (t.object_position - p),
            object_rotation=r.T @ t.object_rotation,
            vision=status,
            vision_age=0.0,
        )

    def truth(self) -> TrueState:
        """Ground truth now (cached until the next step; do not mutate its arrays)."""
        if self._truth is not None:
            return self._truth
        flags = self._view_flags  # this state's view tests, when a vision sample made them
        in_cone, occluded = flags if flags is not None else self._view()[2:]
        self._truth = TrueState(
            time=self.time,
            q=self._qpos[self._arm_q_ix].copy(),
            qdot=self._qvel[self._arm_qdot_ix].copy(),
            vehicle_position=self._qpos[0:3].copy(),
            vehicle_quat=self._quat(),
            v=self._twist(),
            object_position=self._p_object.copy(),
            object_rotation=self._r_object.copy(),
            ee_position=self._p_ee.copy(),
            ee_rotation=self._r_ee.copy(),
            current=self._current.value.copy(),
            in_cone=in_cone,
            occluded=occluded,
        )
        return self._truth


def consecutive_index(index: NDArray[np.int64]) -> slice | NDArray[np.int64]:
    """``index`` as a slice when its entries are consecutive (``a[slice]`` is a view, no
    gather), else the index array itself; both select the same entries."""
    i = np.asarray(index)
    if i.size and np.array_equal(i, np.arange(i[0], i[0] + i.size)):
        return slice(int(i[0]), int(i[0]) + i.size)
    return i
