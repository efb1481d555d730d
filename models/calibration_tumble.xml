<!--
  A calibration run (issue 19): the newtonmeter set on a multi-position table in a
  laboratory (IEEE Std 1293), held on the Earth for 20 s in each of the 24 positions of
  a cube (every body axis up and down, four headings each) and turned to the next in
  5 s (the prescribed law "positions"; 600 s for the 24, cycled for longer records).
  Newtonmeter 0's specific force, g, then points along every body axis in turn: what
  separates the bias differences from the differential scale factors and misalignments
  acting on g, the combinations a floating hull cannot excite (models/hull_waves.xml).
  The site has the exact normal field of the ellipsoid and a laboratory's own gradient
  anomaly (entries up to 10 E, not known: the calibration estimates it). Fly an
  instrument with `testbed simulate models/calibration_tumble.xml --instrument FILE`,
  then `gradnav calibrate` (README, "Calibrating the newtonmeters").
-->
<mujoco model="calibration_tumble">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0"/>

  <extension>
    <plugin plugin="gradnav.gradfield">
      <instance name="field">
        <config key="tensor" value="-1.5401127658812297e-06 -1.5424271385539035e-06 3.082539594440048e-06 6.29126380620922e-18 5.551115123125783e-18 -5.467658344600819e-09"/>
        <config key="gravity" value="-0.0 -0.0 -9.807324143422935"/>
        <config key="earth_rate" value="0.0 4.948115427380088e-05 5.3564069011370095e-05"/>
        <config key="origin" value="0.0 0.0 0.0"/>
      </instance>
    </plugin>
  </extension>

  <custom>
    <numeric name="gradnav/latitude_deg" data="47.26901809829291"/>
    <numeric name="gradnav/height_m" data="300"/>
    <text name="gradnav/field_model" data="ellipsoid"/>
    <text name="gradnav/ellipsoid" data="WGS84"/>
    <numeric name="gradnav/anomaly_max" data="1e-8"/>
    <text name="gradnav/anomaly_known" data="no"/>
    <text name="gradnav/motion" data="positions"/>
    <numeric name="gradnav/dwell_s" data="20"/>
    <numeric name="gradnav/move_s" data="5"/>
    <text name="gradnav/initial_euler_seq" data="ZY"/>
    <numeric name="gradnav/initial_euler_deg" data="30 10"/>
    <numeric name="gradnav/sample_step" data="0.01"/>
    <numeric name="gradnav/duration" data="600"/>
    <!-- The error sizes of models/hull_waves.xml: fly its instrument here. -->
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
    <body name="table">
      <joint name="swing" type="ball"/>
      <geom name="frame" type="box" size="0.6 0.6 0.6" pos="0.5 0.5 0.3" mass="20"
            rgba="0.6 0.7 0.8 0.3" contype="0" conaffinity="0"/>
      <!-- The instrument's mounting: nm0 at the table's centre, the arms along its axes
           (an instrument file with arms places nm1..nm3 from nm0). -->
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
