<!--
  ineqbench scene, 6-DOF vehicle actuation (MuJoCo only).

  Physics options: NED gravity, water density 1000 kg/m^3 with the inertia-box fluid model
  (quadratic drag, Cd about 1 on each body's equivalent inertia box), implicitfast
  integrator so the stiff velocity servos stay stable, 2 ms step (500 Hz; the World can
  change it). The sea current is MuJoCo's opt.wind (velocity of the medium), set by the
  World at run time.

  Actuation:
  - arm: one velocity servo per joint (kv 300 N m s/rad, +-60 N m), tracking qdot;
  - vehicle: body-velocity servos on the site "vehicle_origin" (gear in the site frame, so
    each actuator's velocity is one component of the body twist), kv chosen for a 0.5 s
    time constant with the design added mass, force ranges as thruster saturation.
    6-DOF: surge, sway, heave, roll, pitch, yaw.
-->
<mujoco model="ineqbench_scene_6dof">
  <include file="uvms.xml"/>
  <include file="environment.xml"/>
  <option timestep="0.002" gravity="0 0 9.81" density="1000" viscosity="0.0009"
          integrator="implicitfast" cone="elliptic"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <actuator>
    <velocity name="q1" joint="q1" kv="300" forcerange="-60 60"/>
    <velocity name="q2" joint="q2" kv="300" forcerange="-60 60"/>
    <velocity name="q3" joint="q3" kv="300" forcerange="-60 60"/>
    <velocity name="q4" joint="q4" kv="300" forcerange="-60 60"/>
    <velocity name="q5" joint="q5" kv="300" forcerange="-60 60"/>
    <velocity name="q6" joint="q6" kv="300" forcerange="-60 60"/>
    <velocity name="q7" joint="q7" kv="300" forcerange="-60 60"/>
    <velocity name="surge" site="vehicle_origin" gear="1 0 0 0 0 0" kv="500" forcerange="-300 300"/>
    <velocity name="sway" site="vehicle_origin" gear="0 1 0 0 0 0" kv="500" forcerange="-200 200"/>
    <velocity name="heave" site="vehicle_origin" gear="0 0 1 0 0 0" kv="500" forcerange="-300 300"/>
    <velocity name="roll" site="vehicle_origin" gear="0 0 0 1 0 0" kv="80" forcerange="-80 80"/>
    <velocity name="pitch" site="vehicle_origin" gear="0 0 0 0 1 0" kv="100" forcerange="-100 100"/>
    <velocity name="yaw" site="vehicle_origin" gear="0 0 0 0 0 1" kv="100" forcerange="-80 80"/>
  </actuator>
  <keyframe>
    <!-- the paper's simulation start (section 6): vehicle at [2.15, 1, 3] m, level, heading
         north, arm in the comfortable posture -->
    <key name="paper_start" qpos="2.15 1 3 1 0 0 0  0 1.26 0 -1.25 0 0.09 0"/>
  </keyframe>
</mujoco>
