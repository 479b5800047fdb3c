"""State bundles passed from the world to the kinematics and objectives.

World frame: NED (x north, y east, z down). Vehicle frame: x forward, y starboard, z down.
Quaternions are (w, x, y, z) and rotate vehicle-frame vectors into the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

VISION_STATES: tuple[str, ...] = ("ok", "dropout", "outside", "occluded", "odometry", "none")
"""Vision status of an Estimate:

- ``ok``: a fresh or held vision measurement is in use;
- ``dropout``: the last vision sample was randomly dropped (estimate held or propagated);
- ``outside``: the object left the camera cone (estimate held or propagated);
- ``occluded``: the arm blocks the line of sight (estimate held, or propagated by odometry);
- ``odometry``: vision lost and the estimate propagated by odometry;
- ``none``: no measurement has ever been received.
"""


@dataclass(frozen=True, eq=False)
class Estimate:
    """What the controller knows at one control tick (from sensors, not ground truth).

    Attributes:
        time: simulation time [s].
        q: (7,) joint angles from the encoders [rad].
        vehicle_position: (3,) vehicle origin in the world (navigation) [m].
        vehicle_quat: (4,) vehicle attitude (w, x, y, z) (navigation).
        v: (6,) measured vehicle body twist [u, v, w, p, q, r] in the vehicle frame
            [m/s, rad/s] (navigation: DVL and gyroscopes).
        object_position: (3,) estimated object-frame origin in the vehicle frame [m].
        object_rotation: (3, 3) estimated rotation of the object frame in the vehicle frame.
        vision: status, one of :data:`VISION_STATES`.
        vision_age: time since the last accepted vision sample [s] (inf if none).
    """

    time: float
    q: Array
    vehicle_position: Array
    vehicle_quat: Array
    v: Array
    object_position: Array
    object_rotation: Array
    vision: str = "ok"
    vision_age: float = 0.0


@dataclass(frozen=True, eq=False)
class TrueState:
    """Ground truth at one instant, for metrics only (controllers never see it).

    Attributes:
        time: simulation time [s].
        q: (7,) joint angles [rad].
        qdot: (7,) joint rates [rad/s].
        vehicle_position: (3,) [m], world NED.
        vehicle_quat: (4,) (w, x, y, z).
        v: (6,) body twist in the vehicle frame [m/s, rad/s].
        object_position: (3,) object-frame origin in the world [m].
        object_rotation: (3, 3) object-frame rotation in the world.
        ee_position: (3,) grasp-frame ("ee" site) position in the world [m].
        ee_rotation: (3, 3) grasp-frame rotation in the world.
        current: (3,) sea-current velocity in the world [m/s].
        in_cone: the object centre is inside the camera's view cone.
        occluded: a robot geom blocks the camera-object line of sight.
    """

    time: float
    q: Array
    qdot: Array
    vehicle_position: Array
    vehicle_quat: Array
    v: Array
    object_position: Array
    object_rotation: Array
    ee_position: Array
    ee_rotation: Array
    current: Array
    in_cone: bool
    occluded: bool
