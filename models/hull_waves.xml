<!--
  Real dynamics: a buoyant hull on a ball joint at its centre of buoyancy O, rolling and
  pitching under a wave torque with hydrodynamic damping and a metacentric restoring
  moment (the centre of mass sits below O), stepped by mj_step and sampled at 100 Hz.
  The exact normal field of the ellipsoid (WGS84) with a seeded anomaly U that the
  navigator is not told, biases and a little misalignment: a harder world than the paper's.
-->
<mujoco model="hull_waves">
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="RK4" gravity="0 0 -9.805745252148602"/>

  <extension>
    <plugin plugin="gradnav.gradfield">
      <instance name="field">
        <config key="tensor" value="-1.5401868722994102e-06 -1.5427441457368488e-06 3.0829311082674595e-06 -1.3297825395372099e-18 2.2469215841240236e-18 -5.485108939780269e-09"/>
        <config key="gravity" value="0.0 0.0 -9.805745252148602"/>
        <config key="earth_rate" value="0.0 5.2011042990339445e-05 5.1111109598399074e-05"/>
        <config key="origin" value="0.0 0.0 0.0"/>
      </instance>
    </plugin>
  </extension>

  <custom>
    <numeric name="gradnav/latitude_deg" data="44.5"/>
    <numeric name="gradnav/height_m" data="0"/>
    <text name="gradnav/field_model" data="ellipsoid"/>
    <text name="gradnav/ellipsoid" data="WGS84"/>
    <numeric name="gradnav/anomaly_max" data="3e-10"/>
    <text name="gradnav/anomaly_known" data="no"/>
    <numeric name="gradnav/deflection_arcsec" data="3 -2"/>
    <numeric name="gradnav/gravity_disturbance" data="2e-4"/>
    <text name="gradnav/motion" data="dynamics"/>
    <text name="gradnav/initial_euler_seq" data="Z"/>
    <numeric name="gradnav/initial_euler_deg" data="135"/>
    <numeric name="gradnav/initial_omega" data="0.02 -0.01 0.003"/>
    <!-- Roll, pitch and yaw wave torques, N m, at wave periods of 8, 11 and 30 s. -->
    <numeric name="gradnav/torque_amplitude" data="400 250 40"/>
    <numeric name="gradnav/torque_frequency" data="0.785 0.571 0.209"/>
    <numeric name="gradnav/sample_step" data="0.01"/>
    <numeric name="gradnav/duration" data="120"/>
    <numeric name="gradnav/arm_error_m" data="0.0005 -0.0008 0.001"/>
    <text name="gradnav/error_model" data="calibration"/>
    <numeric name="gradnav/bias_max" data="1e-6"/>
    <numeric name="gradnav/misalignment_std_rad" data="1e-6"/>
    <numeric name="gradnav/scale_factor_std" data="1e-6"/>
    <numeric name="gradnav/noise_std" data="1e-10"/>
    <numeric name="gradnav/quantization" data="1e-12"/>
    <numeric name="gradnav/saturation" data="50"/>
    <numeric name="gradnav/omega0_error_range" data="5e-8 5e-7"/>
  </custom>

  <worldbody>
    <body name="hull">
      <joint name="swing" type="ball" damping="300"/>
      <!-- A 2000 kg hull, centre of mass 0.4 m below O. -->
      <geom name="hull" type="box" size="2.5 1.0 0.5" pos="0 0 -0.4" mass="2000"
            contype="0" conaffinity="0" rgba="0.5 0.5 0.6 0.5"/>
      <site name="nm0" pos="0 0 -0.2" size="0.03"/>
      <site name="nm1" pos="1 0 -0.2" size="0.03"/>
      <site name="nm2" pos="0 1 -0.2" size="0.03"/>
      <site name="nm3" pos="0 0 0.8" size="0.03"/>
    </body>
  </worldbody>

  <sensor>
    <plugin name="nm0" instance="field" objtype="site" objname="nm0"/>
    <plugin name="nm1" instance="field" objtype="site" objname="nm1"/>
    <plugin name="nm2" instance="field" objtype="site" objname="nm2"/>
    <plugin name="nm3" instance="field" objtype="site" objname="nm3"/>
  </sensor>
</mujoco>
