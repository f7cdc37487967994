<!-- Scene for viewing: the hull of vessel.xml on a water plane, with light and camera.
     NED world (z down), so "up" is -z. Contacts stay disabled (a plane would brake the hull). -->
<mujoco model="ftsmc_scene">
  <include file="vessel.xml"/>
  <visual>
    <global azimuth="-120" elevation="-25"/>
    <map zfar="20000"/>
  </visual>
  <asset>
    <texture name="water" type="2d" builtin="checker" rgb1="0.10 0.30 0.50" rgb2="0.12 0.34 0.55"
             width="512" height="512"/>
    <material name="water" texture="water" texrepeat="40 40" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 -1000" dir="0 0 1" directional="true"/>
    <geom name="water" type="plane" size="2000 2000 1" material="water" contype="0" conaffinity="0"/>
    <camera name="overview" pos="-600 -600 -500" xyaxes="0.707 -0.707 0 -0.4 -0.4 -0.82"/>
  </worldbody>
</mujoco>
