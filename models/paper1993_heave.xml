<!--
  The paper's section 7 motion on a heaving ship: paper1993.xml with its ball joint on a
  carriage that heaves 1.5 m at 9 s, surges 0.6 m at 12 s and sways 0.8 m at 14 s
  (accelerations up to 0.73 m/s^2). The navigator is told a branch hint (a compass 10
  deg off): a moving pivot's a_0 cannot tell the branches apart.

  What follows is paper1993.xml's description:
  The acceptance scenario of Lebedev & Tkachenko (1993), section 7 (SPEC section 4).

  A rigid body swings about the point O (the ball joint at the world origin) with the
  prescribed absolute rate omega_i = alpha_i sin(nu_i t), body axes. Four newtonmeters:
  nm0 at M0, nm1..nm3 at M0 + rho_i e_i with rho_i = 1 m. The navigator is told
  rho_i* = rho_i + 1e-3 m and an initial rate 5e-8..5e-7 s^-1 off the truth.

  Copy this file to make a new scenario: every parameter is in <custom> (see
  testbed/scenario.py for the list) or in the MJCF itself (the site positions are the
  true arms). The plugin config below is what `testbed field` prints with its mjcf flag for the
  position; the testbed recomputes it from <custom> on every load.
-->
<mujoco model="paper1993_heave">
  <compiler angle="radian"/>
  <!-- Gravity is the plugin's business: MuJoCo's uniform gravity is off. -->
  <option timestep="0.01" gravity="0 0 0"/>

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
    <!-- Position and field: phi = 0.825 rad, h = 5 m, (7.1) with GRS80, U = 0. -->
    <numeric name="gradnav/latitude_deg" data="47.26901809829291"/>
    <numeric name="gradnav/height_m" data="5"/>
    <text name="gradnav/field_model" data="paper"/>
    <text name="gradnav/ellipsoid" data="GRS80"/>
    <numeric name="gradnav/anomaly_max" data="0"/>
    <text name="gradnav/anomaly_known" data="yes"/>
    <!-- Motion: omega_i = alpha_i sin(nu_i t); C(0): 60 deg about the vertical, then
         5 deg about the body y axis. -->
    <text name="gradnav/motion" data="sine"/>
    <numeric name="gradnav/omega_amplitude" data="0.3 0.03 0.015"/>
    <numeric name="gradnav/omega_frequency" data="1 0.31 0.31"/>
    <text name="gradnav/initial_euler_seq" data="ZY"/>
    <numeric name="gradnav/initial_euler_deg" data="60 5"/>
    <!-- The carriage: heave, surge, sway (ENU: sway east, surge north, heave up). -->
    <text name="gradnav/carriage" data="waves"/>
    <numeric name="gradnav/wave_amplitude_m" data="0.8 0.6 1.5"/>
    <numeric name="gradnav/wave_period_s" data="14 12 9"/>
    <numeric name="gradnav/wave_phase_rad" data="0.4 1.1 0"/>
    <numeric name="gradnav/hint_heading_error_deg" data="10"/>
    <!-- Sampling. -->
    <numeric name="gradnav/sample_step" data="0.01"/>
    <numeric name="gradnav/duration" data="150"/>
    <!-- Sensor errors: told arms 1e-3 m long, white noise 1e-10 m/s^2. -->
    <numeric name="gradnav/arm_error_m" data="0.001 0.001 0.001"/>
    <numeric name="gradnav/noise_std" data="1e-10"/>
    <numeric name="gradnav/omega0_error_range" data="5e-8 5e-7"/>
    <text name="gradnav/error_model" data="arm_lengths"/>
  </custom>

  <worldbody>
    <!-- The carriage: the pivot O translates along the world axes. -->
    <body name="carriage">
      <joint name="sway" type="slide" axis="1 0 0"/>
      <joint name="surge" type="slide" axis="0 1 0"/>
      <joint name="heave" type="slide" axis="0 0 1"/>
      <geom name="deck" type="box" size="0.8 0.8 0.05" pos="0 0 0.9" mass="100"
            contype="0" conaffinity="0"/>
    <body name="hull">
      <joint name="swing" type="ball"/>
      <geom name="frame" type="box" size="0.6 0.6 0.6" pos="0.5 0.5 0.2" mass="20"
            rgba="0.6 0.7 0.8 0.3" contype="0" conaffinity="0"/>
      <!-- M0 sits 0.3 m below O; the navigator does not know this offset. -->
      <site name="nm0" pos="0 0 -0.3" size="0.03"/>
      <site name="nm1" pos="1 0 -0.3" size="0.03"/>
      <site name="nm2" pos="0 1 -0.3" size="0.03"/>
      <site name="nm3" pos="0 0 0.7" size="0.03"/>
    </body>
    </body>
  </worldbody>

  <sensor>
    <plugin name="nm0" instance="field" objtype="site" objname="nm0"/>
    <plugin name="nm1" instance="field" objtype="site" objname="nm1"/>
    <plugin name="nm2" instance="field" objtype="site" objname="nm2"/>
    <plugin name="nm3" instance="field" objtype="site" objname="nm3"/>
  </sensor>
</mujoco>
