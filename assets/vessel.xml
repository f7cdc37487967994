<!--
  ftsmc-mj hull: the 3-DOF surface vessel of the paper (Section 4, Table 1, eq. 29-31).
  Frame: world x = north, y = east, z = down (NED). Joint angle "yaw" = heading psi (rad).
  Sources of every number: assets/README.md.

  This file is the rigid body only. ftsmc_mj/plant.py, at load time,
    * sets the motors' gear to the columns of K = M_RB M^-1 (times CTRL_SCALE), so that MuJoCo
      applies K tau in the body frame at every integrator stage (the paper's added mass);
    * sets the saturating motors' forcerange per scenario (none in case 4.1, eq. 38 in 4.2);
    * fills userdata for the per-stage damping / Coriolis / current callback
      (_native/passive.c) and writes the held wind (and current load) into the hull's
      xfrc_applied once per control period;
    * with actuators.kind = "thrusters", replaces the three motors by thruster actuators
      (ftsmc_mj/actuators.py).
  Loaded alone in MuJoCo's viewer it is a plain 6.3e7 kg rigid body.
-->
<mujoco model="ftsmc_vessel">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 0">
    <!-- No contacts (a floor would brake the hull), no constraints (no limits, no equality),
         no gravity (planar joints): skipping these stages cuts mj_step from 7.2 to 6.0 us
         here (benchmarks/bench_step.py) and changes no number (tests/test_plant.py). -->
    <flag contact="disable" constraint="disable" gravity="disable"/>
  </option>
  <!-- nuserdata is set by plant.py to the size of plant_layout.USERDATA (read by
       _native/passive.c) -->

  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <!-- ctrl is in units of CTRL_SCALE = 2^20 N (N*m): keeps |ctrl| far below MuJoCo's 1e10
         limit (mjMAXVAL, above which MuJoCo silently zeroes all actuator forces), and the
         power-of-two scale makes tau = ctrl * 2^20 exact in floating point. -->
    <motor ctrllimited="false"/>
  </default>

  <worldbody>
    <body name="hull" pos="0 0 0">
      <!-- M_RB = diag(m, m, Iz_rb), CoM at the body origin. Ix, Iy only need to be positive. -->
      <inertial pos="0 0 0" mass="6.3e7" diaginertia="1e11 1e11 1.347609375e11"/>
      <joint name="surge_n" type="slide" axis="1 0 0" limited="false"/>
      <joint name="sway_e" type="slide" axis="0 1 0" limited="false"/>
      <joint name="yaw" type="hinge" axis="0 0 1" limited="false"/>
      <site name="cg" pos="0 0 0" size="2"/>
      <site name="bow" pos="92.5 0 0" size="2"/>
      <site name="stern" pos="-92.5 0 0" size="2"/>
      <!-- visual hull: 185 m x 39.2 m, draft 10.6 m below (z down), freeboard 8 m above -->
      <geom name="hull_body" type="box" pos="-9.8 0 1.3" size="82.7 19.6 9.3" rgba="0.55 0.15 0.12 1"/>
      <geom name="hull_bow" type="cylinder" pos="72.9 0 1.3" size="19.6 9.3" rgba="0.55 0.15 0.12 1"/>
      <geom name="bridge" type="box" pos="-78 0 -14" size="8 17 6" rgba="0.9 0.9 0.9 1"/>
    </body>
  </worldbody>

  <actuator>
    <!-- control tau = [X, Y, N], body frame; forcerange set per scenario by plant.py -->
    <motor name="tau_X" site="cg" gear="1048576 0 0 0 0 0"/>
    <motor name="tau_Y" site="cg" gear="0 1048576 0 0 0 0"/>
    <motor name="tau_N" site="cg" gear="0 0 0 0 0 1048576"/>
  </actuator>

  <keyframe>
    <!-- paper eq. 35: eta(0) = [-1, 149, 0.2], eta_dot(0) = 0 -->
    <key name="paper" qpos="-1 149 0.2" qvel="0 0 0"/>
  </keyframe>
</mujoco>
