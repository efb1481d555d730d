"""testbed: the simulated world of the gradnav hardware-in-the-loop testbed.

MuJoCo integrates a rigid body on a ball joint; a C sensor plugin (``gradfield``)
reads four site-mounted 3-axis newtonmeters in the Earth's gravity-gradient field;
error models turn ideal readings into realistic ones; truth is written beside every
run; :mod:`testbed.bus.streaming` puts the readings on a CAN bus.

The frame, unit and sign conventions are those of :mod:`gradnav` (see its package
docstring): E body, J ENU, I inertial (MuJoCo's world, equal to J at t = 0),
``mat_je`` maps body to ENU coordinates, quaternions scalar first.
"""
# Kept free of imports: `import mujoco` imports this package (the `mujoco.plugins`
# entry point is testbed.plugin:register).
