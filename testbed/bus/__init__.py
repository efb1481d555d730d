"""The testbed's side of the bus: readings streamed as the newtonmeter unit would.

=========================  =========================================================
module                     what
=========================  =========================================================
:mod:`.streaming`          the only testbed module that sends on a bus: pacing,
                           queueing, logs
:mod:`.faults`             a data path that misbehaves as hardware does, seeded and
                           recorded
=========================  =========================================================
"""
