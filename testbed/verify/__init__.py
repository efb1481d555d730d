"""Verdicts: the testbed as an acceptance bench for any navigator.

A *suite* (:mod:`.suite`, a TOML file) lists test cases: a scenario, seeds, a duration,
faults, the device's start and restarts, and named requirements with thresholds. Each
case is run as ``testbed hil`` runs it, the device under test scored live
(:class:`testbed.hil.dut.LiveScore`); each requirement (:mod:`.requirements`) gets pass,
fail or inconclusive with its measured value and margin; ``testbed verify`` prints the
table and writes ``junit.xml`` and ``index.html`` (:mod:`.report`).

=========================  =========================================================
module                     what
=========================  =========================================================
:mod:`.suite`              the suite file: cases, defaults, checked when it loads
:mod:`.requirements`       the requirement kinds, their verdicts, the chi-square test
:mod:`.runner`             the runs (Dask on the in-process bus), the verdicts
:mod:`.report`             the table, JUnit XML, the HTML page
=========================  =========================================================
"""
