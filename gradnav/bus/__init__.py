"""The bus side: CAN frames in and out, as a hardware driver would handle them.

=====================  =============================================================
module                 what
=====================  =============================================================
:mod:`.e2e`            AUTOSAR E2E protection: the CRCs, the freshness value, the
                       counter check (knows no DBC)
:mod:`.bustiming`      bits on the wire, frame times, bus load (ISO 11898-1)
:mod:`.dbc`            a DBC message's attributes: its one E2E description
:mod:`.frames`         the DBC model of the reading frames and their codec
:mod:`.packing`        the codec's per-message packers, written out as code
:mod:`.navframes`      the navigator's answer (:class:`~gradnav.solution.NavSolution`)
                       as frames, and back
:mod:`.profiles`       frame profiles: which DBC messages carry a sample and an answer
:mod:`.receiver`       frames to samples and gaps, with exact health counters
:mod:`.rxstats`        the receiver's counters (per newtonmeter, SYNC, in total)
:mod:`.busreader`      a bus drained in a thread into a receiver
:mod:`.logs`           CAN log files in, a bad line as one error
=====================  =============================================================

Every frame fact (ID, length, scale, E2E profile, Data ID, counter range) is read from
the DBC (``gradnav/data/gradnav.dbc``); none is repeated in Python.
"""
