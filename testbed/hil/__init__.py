"""The hardware-in-the-loop run: the world live, the device under test scored.

=========================  =========================================================
module                     what
=========================  =========================================================
:mod:`.loop`               ``testbed hil``: world, stream, device under test, batch
                           estimate, run directory
:mod:`.dut`                the live score of whatever navigator answers on the bus
:mod:`.report`             the results table and the plots
=========================  =========================================================
"""
