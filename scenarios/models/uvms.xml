<!--
  ineqbench UVMS: a Girona-500-like vehicle carrying a 7-DOF electric arm under its bow.

  This file is self-contained (no <include>) and is read by both MuJoCo and
  pinocchio.buildModelFromMJCF, so simulation and kinematics share one source of truth.

  Frames and units
  - World: NED (x north, y east, z down); the scene sets gravity to +9.81 m/s^2 along z.
  - Vehicle body frame "vehicle": x forward (surge), y starboard (sway), z down (heave),
    origin at the geometric centre of the hull. The vehicle velocity v of the paper is the
    body twist in this frame: [u, v, w, p, q, r] (m/s, rad/s).
  - Lengths in metres, masses in kilograms, angles in radians.

  Vehicle (approximate public figures of the Girona 500): about 1.5 x 1.0 x 0.9 m, three
  hulls (one upper, two lower), 140 kg hull plus 5 kg of syntactic foam at the top.
  The hull body carries an explicit inertia equal to that of a uniform 1.5 x 1.0 x 1.0 m box
  of its mass, so MuJoCo's inertia-box fluid model sees a hull of that size.

  Buoyancy: gravcomp applies an upward force at a body's centre of mass. The jointless body
  "buoyancy" sits at the centre of buoyancy, 0.15 m above the hull's centre of mass, and
  carries (with the arm links' own gravcomp) the displaced-water force. Design values:
    total mass M = 140 + 5 + 25 = 170 kg, net buoyancy +1 % of weight (slightly positive,
    as is usual for AUVs so that a dead vehicle surfaces);
    arm links: gravcomp 0.8 (an arm of mean density 1250 kg/m^3, nearly neutral);
    foam: gravcomp g_b with 5 g_b = 1.01 M - 0.8 * 25 = 151.7  ->  g_b = 30.34.
  The centre of buoyancy above the centre of mass gives passive roll and pitch stability
  (the 4-DOF variant has no roll and pitch actuators). It sits 0.028 m forward of the hull's
  centre of mass so that the vehicle floats level with the arm in its home posture (the
  arm's net weight, 0.2 * 25 kg at x = 0.83 m, is balanced by the net foam lift of
  (30.34 - 1) * 5 kg at x = 0.028 m): a vehicle is trimmed by ballast before a dive.

  Arm: a public stand-in of the same lineage as the TRIDENT arm (joint limits of the MARIS
  arm, see the README's known limitations). Its forward kinematics is the chain
    Tz(0.283) Rz(q1) Ry(q2) Tz(0.4315) Rz(q3) Tx(-0.1455) Ry(q4) Tz(0.42) Rz(q5) Ry(q6)
    Tz(0.132) Rz(q7)
  mounted "upside down" under the bow: in the NED vehicle frame its base z axis points
  down, so the base frame has the vehicle's orientation. The grasp frame "ee" is 0.10 m
  beyond the wrist flange (palm of the hand), z along the approach direction.

  Sites (pinocchio operational frames): vehicle_origin, buoyancy_centre, arm_base, elbow,
  wrist, ee, camera. The camera site has its z axis on the optical axis (looking down).

  Actuators are not part of this file: the scene files of the 4-DOF and 6-DOF variants add
  them, so pinocchio sees the kinematic model only.

  Collision bits: robot geoms have contype 2 / conaffinity 1, environment geoms
  contype 1 / conaffinity 2: the arm never collides with the hull (it touches it at rest)
  but can hit the sea floor and the object.
-->
<mujoco model="ineqbench_uvms">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="robot">
      <geom contype="2" conaffinity="1" condim="3" friction="0.8 0.02 0.001" group="1"/>
      <default class="hull">
        <geom type="capsule" rgba="0.95 0.75 0.1 1"/>
      </default>
      <default class="frame">
        <geom type="box" rgba="0.25 0.25 0.28 1" mass="0"/>
      </default>
      <default class="link">
        <geom type="capsule" size="0.045" rgba="0.7 0.72 0.75 1"/>
        <!-- armature: reflected rotor inertia of a geared joint drive (0.5 kg m^2, e.g. a
             2e-5 kg m^2 rotor through a 160:1 gear). It also keeps kv * dt / I below 2 for
             the wrist links, so the velocity servos (kv 300) stay stable at dt = 2 ms when
             their force saturates (MuJoCo then treats the actuator explicitly). -->
        <joint type="hinge" damping="2.0" armature="0.5" limited="true"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="vehicle" pos="0 0 0">
      <freejoint name="vehicle"/>
      <inertial pos="0 0 0.05" mass="140" diaginertia="23.33 37.92 37.92"/>
      <site name="vehicle_origin" pos="0 0 0" size="0.03" rgba="1 0 0 1"/>
      <!-- three hulls -->
      <geom class="hull" name="hull_upper" fromto="-0.60 0 -0.30  0.60 0 -0.30" size="0.15" mass="0"/>
      <geom class="hull" name="hull_port" fromto="-0.60 -0.35 0.30  0.60 -0.35 0.30" size="0.12" mass="0"/>
      <geom class="hull" name="hull_starboard" fromto="-0.60 0.35 0.30  0.60 0.35 0.30" size="0.12" mass="0"/>
      <!-- frame joining the hulls -->
      <geom class="frame" name="frame_fore_port" pos="0.40 -0.18 0" size="0.03 0.20 0.30"/>
      <geom class="frame" name="frame_fore_starboard" pos="0.40 0.18 0" size="0.03 0.20 0.30"/>
      <geom class="frame" name="frame_aft_port" pos="-0.40 -0.18 0" size="0.03 0.20 0.30"/>
      <geom class="frame" name="frame_aft_starboard" pos="-0.40 0.18 0" size="0.03 0.20 0.30"/>
      <geom class="frame" name="arm_mount" pos="0.55 0 0.38" size="0.08 0.10 0.04"/>
      <!-- camera housing and optical frame (z axis = optical axis, looking down) -->
      <geom class="frame" name="camera_housing" pos="0.45 0.25 0.40" size="0.05 0.08 0.04"/>
      <site name="camera" pos="0.45 0.25 0.45" size="0.02" rgba="0 1 1 1"/>
      <camera name="camera" pos="0.45 0.25 0.45" xyaxes="0 1 0 1 0 0" fovy="70"/>
      <!-- syntactic foam at the centre of buoyancy: carries the buoyancy force -->
      <body name="buoyancy" pos="0.028 0 -0.10" gravcomp="30.34">
        <inertial pos="0 0 0" mass="5" diaginertia="0.01 0.01 0.01"/>
        <site name="buoyancy_centre" pos="0 0 0" size="0.02" rgba="0 0 1 1"/>
      </body>
      <!-- arm base: vehicle orientation (its z axis points down, i.e. mounted upside down) -->
      <site name="arm_base" pos="0.55 0 0.45" size="0.02" rgba="1 1 0 1"/>
      <geom class="link" name="arm_column" fromto="0.55 0 0.45  0.55 0 0.70" size="0.05" mass="0"/>
      <body name="link1" pos="0.55 0 0.733" gravcomp="0.8">
        <joint class="link" name="q1" axis="0 0 1" range="-2.9 2.9"/>
        <inertial pos="0 0 0" mass="4" diaginertia="0.02 0.02 0.01"/>
        <geom class="link" name="link1_geom" type="sphere" size="0.06" mass="0"/>
        <body name="link2" pos="0 0 0" gravcomp="0.8">
          <joint class="link" name="q2" axis="0 1 0" range="-1.6 1.65"/>
          <inertial pos="0 0 0.2" mass="5" diaginertia="0.08 0.08 0.01"/>
          <geom class="link" name="link2_geom" fromto="0 0 0.05  0 0 0.40" mass="0"/>
          <body name="link3" pos="0 0 0.4315" gravcomp="0.8">
            <joint class="link" name="q3" axis="0 0 1" range="-2.9 2.9"/>
            <inertial pos="-0.07 0 0" mass="4" diaginertia="0.01 0.02 0.02"/>
            <geom class="link" name="link3_geom" fromto="0 0 0  -0.1455 0 0" size="0.05" mass="0"/>
            <body name="link4" pos="-0.1455 0 0" gravcomp="0.8">
              <joint class="link" name="q4" axis="0 1 0" range="-2.95 0.01"/>
              <inertial pos="0 0 0.2" mass="4" diaginertia="0.06 0.06 0.01"/>
              <site name="elbow" pos="0 0 0" size="0.02" rgba="1 0 1 1"/>
              <geom class="link" name="link4_geom" fromto="0 0 0.05  0 0 0.39" size="0.04" mass="0"/>
              <body name="link5" pos="0 0 0.42" gravcomp="0.8">
                <joint class="link" name="q5" axis="0 0 1" range="-2.9 2.9"/>
                <inertial pos="0 0 0" mass="3" diaginertia="0.01 0.01 0.005"/>
                <site name="wrist" pos="0 0 0" size="0.02" rgba="1 0.5 0 1"/>
                <geom class="link" name="link5_geom" type="sphere" size="0.05" mass="0"/>
                <body name="link6" pos="0 0 0" gravcomp="0.8">
                  <joint class="link" name="q6" axis="0 1 0" range="-1.65 1.25"/>
                  <inertial pos="0 0 0.07" mass="2" diaginertia="0.005 0.005 0.002"/>
                  <geom class="link" name="link6_geom" fromto="0 0 0.04  0 0 0.12" size="0.035" mass="0"/>
                  <body name="link7" pos="0 0 0.132" gravcomp="0.8">
                    <joint class="link" name="q7" axis="0 0 1" range="-2.8 2.8"/>
                    <inertial pos="0 0 0.05" mass="3" diaginertia="0.01 0.01 0.005"/>
                    <geom class="link" name="hand_palm" type="box" size="0.05 0.04 0.03" pos="0 0 0.03" mass="0"/>
                    <geom class="link" name="finger_a" type="box" size="0.01 0.03 0.05" pos="0.04 0 0.10" mass="0"/>
                    <geom class="link" name="finger_b" type="box" size="0.01 0.03 0.05" pos="-0.04 0 0.10" mass="0"/>
                    <site name="ee" pos="0 0 0.10" size="0.02" rgba="0 1 0 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <keyframe>
    <!-- vehicle at the origin, arm in the comfortable posture of the stand-in arm -->
    <key name="home" qpos="0 0 0 1 0 0 0  0 1.26 0 -1.25 0 0.09 0"/>
  </keyframe>
</mujoco>
