<!--
  ineqbench environment (MuJoCo only; included by the scene files).

  NED world: the sea floor is a plane at depth 4.815 m (normal pointing up, i.e. along -z),
  the object is the black box of the TRIDENT trials, 0.40 x 0.15 x 0.13 m, resting on the
  floor with its centre at [2.5, 2, 4.75] m. The object frame "object" has the world's
  orientation (z down); the site "grasp" is the grasp target on top of the box.
  Scenarios move the object (and the floor) through the World API, not by editing this file.
  Environment geoms: contype 1 / conaffinity 2 (see the robot file).
-->
<mujoco model="ineqbench_environment">
  <asset>
    <texture name="seabed" type="2d" builtin="checker" rgb1="0.45 0.40 0.30" rgb2="0.38 0.34 0.26" width="256" height="256"/>
    <material name="seabed" texture="seabed" texrepeat="8 8" reflectance="0"/>
    <texture name="water" type="skybox" builtin="gradient" rgb1="0.1 0.35 0.5" rgb2="0.0 0.05 0.1" width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="sun" pos="2.5 1.5 -2" dir="0 0 1" directional="true" diffuse="0.7 0.7 0.7"/>
    <geom name="seafloor" type="plane" size="20 20 0.1" pos="2.5 2 4.815" euler="3.14159265358979 0 0"
          material="seabed" contype="1" conaffinity="2" group="0"/>
    <body name="object" pos="2.5 2 4.75">
      <geom name="box" type="box" size="0.20 0.075 0.065" rgba="0.05 0.05 0.05 1" mass="5"
            contype="1" conaffinity="2" group="0"/>
      <site name="object" pos="0 0 0" size="0.02" rgba="1 0 0 1"/>
      <site name="grasp" pos="0 0 -0.125" size="0.02" rgba="0 1 0 1"/>
    </body>
    <camera name="overview" pos="-1.0 -2.5 1.5" xyaxes="-0.771 0.636 0 0.267 0.324 -0.908" fovy="55"/>
  </worldbody>
</mujoco>
