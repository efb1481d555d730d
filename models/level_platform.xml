<!--
  A closed loop: a platform on the ball joint, balanced on its pivot (no pendulum to
  right it), rocked by wave torques, and held level by a controller in the world
  (gradnav/controller "level") whose torques come from the navigator's roll, pitch and
  rate frames on the bus. Run it with `testbed hil models/level_platform.xml`; with
  the device under test "none" (no navigator) the controller stays passive and the
  platform drifts.

  The controller waits for the first answer with an attitude (the navigator's start-up,
  about 10 s), levels the platform, and from gradnav/level_settle_s on the report holds
  the true tilt to its bound. Its torque reaches the body through an actuator of four
  first-order lags (testbed/controllers.py: a torque step would spoil the navigator's
  integral of the angular acceleration).
-->
<mujoco model="level_platform">
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="RK4" gravity="0 0 -9.808235710975064"/>

  <extension>
    <plugin plugin="gradnav.gradfield">
      <instance name="field">
        <config key="tensor" value="-1.5403622794317926e-06 -1.5426404258006236e-06 3.0830027052324164e-06 0.0 0.0 -5.4851093158585885e-09"/>
        <config key="gravity" value="0.0 0.0 -9.808235710975064"/>
        <config key="earth_rate" value="0.0 4.948115427380088e-05 5.3564069011370095e-05"/>
        <config key="origin" value="0.0 0.0 0.0"/>
      </instance>
    </plugin>
  </extension>

  <custom>
    <numeric name="gradnav/latitude_deg" data="47.26901809829291"/>
    <numeric name="gradnav/height_m" data="5"/>
    <text name="gradnav/field_model" data="paper"/>
    <text name="gradnav/anomaly_known" data="yes"/>
    <text name="gradnav/motion" data="dynamics"/>
    <text name="gradnav/controller" data="level"/>
    <!-- Heading 30 deg, level at the start; a slow yaw keeps the azimuth observable. -->
    <text name="gradnav/initial_euler_seq" data="Z"/>
    <numeric name="gradnav/initial_euler_deg" data="30"/>
    <numeric name="gradnav/initial_omega" data="0 0 0.01"/>
    <!-- Waves: 16 s and 21 s periods about x and y, and a weak yaw torque. -->
    <numeric name="gradnav/torque_amplitude" data="0.02 0.015 0.005"/>
    <numeric name="gradnav/torque_frequency" data="0.39 0.3 0.11"/>
    <!-- The platform's inertia about O (the box below: 100 kg, 2 x 2 x 0.2 m). -->
    <numeric name="gradnav/level_inertia" data="33.67 33.67 66.67"/>
    <numeric name="gradnav/level_frequency" data="0.8"/>
    <numeric name="gradnav/level_damping" data="0.8"/>
    <numeric name="gradnav/actuator_lag_s" data="0.1"/>
    <numeric name="gradnav/level_settle_s" data="30"/>
    <numeric name="gradnav/sample_step" data="0.01"/>
    <numeric name="gradnav/duration" data="60"/>
    <numeric name="gradnav/arm_error_m" data="0.001 0.001 0.001"/>
    <numeric name="gradnav/noise_std" data="1e-10"/>
    <numeric name="gradnav/omega0_error_range" data="5e-8 5e-7"/>
  </custom>

  <worldbody>
    <body name="hull">
      <joint name="swing" type="ball" damping="5"/>
      <!-- Centred on O: the platform is balanced, gravity does not right it. -->
      <geom name="deck" type="box" size="1 1 0.1" mass="100" contype="0" conaffinity="0"/>
      <site name="nm0" pos="0 0 0.15" size="0.03"/>
      <site name="nm1" pos="1 0 0.15" size="0.03"/>
      <site name="nm2" pos="0 1 0.15" size="0.03"/>
      <site name="nm3" pos="0 0 1.15" size="0.03"/>
    </body>
  </worldbody>

  <sensor>
    <plugin name="nm0" instance="field" objtype="site" objname="nm0"/>
    <plugin name="nm1" instance="field" objtype="site" objname="nm1"/>
    <plugin name="nm2" instance="field" objtype="site" objname="nm2"/>
    <plugin name="nm3" instance="field" objtype="site" objname="nm3"/>
  </sensor>
</mujoco>
