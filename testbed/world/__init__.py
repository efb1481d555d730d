"""The simulated world: MuJoCo, the field, the motion, the sensor errors, the truth.

=========================  =========================================================
module                     what
=========================  =========================================================
:mod:`.field`              the gravity field at the pivot: (7.1), the exact ellipsoid
                           field, anomalies, deflection of the vertical
:mod:`.truth`              truth trajectories of prescribed motions
:mod:`.motions`            motion and carriage laws (registries)
:mod:`.sensor_models`      the newtonmeter error models, seeded
:mod:`.scenario`           an MJCF scenario file and its ``gradnav/*`` parameters
:mod:`.simulation`         a whole run: readings, truth and what the navigator is told
:mod:`.live`               the world stepped sample by sample while the bus runs
:mod:`.controllers`        controllers acting on the navigator's answers (registry)
=========================  =========================================================

The gradfield MuJoCo plugin itself is :mod:`testbed.plugin`.
"""
