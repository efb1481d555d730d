<!--
  A vehicle's manoeuvre: pendulum.xml's swinging frame hung in a vehicle that, from
  rest, accelerates and brakes at up to 1 m/s^2 east, 0.8 m/s^2 north and 0.2 m/s^2 up
  (periods 8, 12 and 6 s; it stays within 6 m of its start). The frame swings under
  the vehicle's inertial load (the carriage's slide forces are solved at every RK4
  stage). The navigator is told a branch hint (a compass 10 deg off).

  What follows is pendulum.xml's description:
  Real dynamics: a heavy frame swinging freely about O under gravity, with a little
  joint damping, stepped by mj_step (RK4, 2 ms) and sampled at 100 Hz. Same four
  newtonmeters and field as the paper's scenario; the motion is MuJoCo's, not a law.

  MuJoCo's uniform gravity drives the dynamics (option/gravity = normal gravity at O
  along -z); the sensors see the full rotating field through the gradfield plugin.
-->
<mujoco model="vehicle">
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
    <!-- Released 8 deg off the plumb line, turning slowly about the vertical. -->
    <text name="gradnav/initial_euler_seq" data="ZX"/>
    <numeric name="gradnav/initial_euler_deg" data="30 8"/>
    <numeric name="gradnav/initial_omega" data="0 0.05 0.02"/>
    <text name="gradnav/carriage" data="manoeuvre"/>
    <numeric name="gradnav/manoeuvre_acceleration" data="1.0 0.8 0.2"/>
    <numeric name="gradnav/manoeuvre_period_s" data="8 12 6"/>
    <numeric name="gradnav/hint_heading_error_deg" data="10"/>
    <numeric name="gradnav/sample_step" data="0.01"/>
    <numeric name="gradnav/duration" data="60"/>
    <numeric name="gradnav/arm_error_m" data="0.001 0.001 0.001"/>
    <numeric name="gradnav/noise_std" data="1e-10"/>
    <numeric name="gradnav/omega0_error_range" data="5e-8 5e-7"/>
  </custom>

  <worldbody>
    <!-- The vehicle: the pivot O translates along the world axes. -->
    <body name="carriage">
      <joint name="east" type="slide" axis="1 0 0"/>
      <joint name="north" type="slide" axis="0 1 0"/>
      <joint name="up" type="slide" axis="0 0 1"/>
      <geom name="chassis" type="box" size="1 2 0.3" pos="0 0 0.5" mass="1500"
            contype="0" conaffinity="0"/>
    <body name="hull">
      <joint name="swing" type="ball" damping="0.5"/>
      <!-- The mass hangs 1.5 m below O. -->
      <geom name="bob" type="sphere" size="0.3" pos="0 0 -1.5" mass="50"
            contype="0" conaffinity="0"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 -1.5" size="0.03" mass="2"
            contype="0" conaffinity="0"/>
      <site name="nm0" pos="0 0 -1.2" size="0.03"/>
      <site name="nm1" pos="1 0 -1.2" size="0.03"/>
      <site name="nm2" pos="0 1 -1.2" size="0.03"/>
      <site name="nm3" pos="0 0 -0.2" size="0.03"/>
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
