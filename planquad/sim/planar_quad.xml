<!-- Planar (3-DoF) quadrotor of the paper: slide X, slide Z, hinge theta about +y.
     Defaults are the paper's nominal values (Table 1: m = g = J_y = l = 1, SI).
     planquad edits mass, inertia, arm, gravity and the actuator lag through MjSpec;
     the names below are the ones it looks up. -->
<mujoco model="planar_quad">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -1">
    <flag autoreset="disable" contact="disable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="64" height="64"
             rgb1="0.92 0.92 0.92" rgb2="0.82 0.82 0.82"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
    <material name="frame" rgba="0.2 0.2 0.25 1"/>
    <material name="rotor1" rgba="0.85 0.3 0.2 1"/>
    <material name="rotor2" rgba="0.2 0.45 0.85 1"/>
  </asset>

  <worldbody>
    <light pos="0 -6 6" dir="0 1 -1" directional="true"/>
    <!-- A back wall in the X-Z plane, for the eye only (contacts are disabled). -->
    <geom name="backdrop" type="plane" size="20 20 0.1" pos="0 3 0" zaxis="0 -1 0"
          material="grid" contype="0" conaffinity="0"/>
    <body name="vehicle">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="theta" type="hinge" axis="0 1 0"/>
      <!-- Explicit inertial: mass m and J_y (the x and z entries never act, as
           those rotations are not degrees of freedom). -->
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <geom name="beam" type="box" size="1 0.04 0.03" material="frame"
            contype="0" conaffinity="0"/>
      <geom name="rotor1" type="cylinder" size="0.25 0.02" pos="-1 0 0.08"
            material="rotor1" contype="0" conaffinity="0"/>
      <geom name="rotor2" type="cylinder" size="0.25 0.02" pos="1 0 0.08"
            material="rotor2" contype="0" conaffinity="0"/>
      <!-- Rotor 1 at body x = -l, rotor 2 at +l: F_z = F1 + F2, M_y = (F1 - F2) l. -->
      <site name="rotor1" pos="-1 0 0"/>
      <site name="rotor2" pos="1 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Ideal thrust along the site's +z; planquad switches these to
         dyntype="filter" (dynprm = T1, gainprm = T2) for the lag T2/(T1 s + 1). -->
    <general name="rotor1" site="rotor1" gear="0 0 1 0 0 0"/>
    <general name="rotor2" site="rotor2" gear="0 0 1 0 0 0"/>
  </actuator>
</mujoco>
