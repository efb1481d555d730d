"""The batch report's memory grows linearly with the record, at a bounded cost a sample.

Measured with tracemalloc (numpy's arrays are traced; BLAS's own buffers and the
interpreter are not), so the figures are deterministic: the peak of the memory
allocated during ``Navigator.result()`` (every default method: paper, whole_record,
smoothed; the paper's phases shortened to the record, gradnav.estimation.navconfig.phases_for) on
60 s and 120 s of the synthetic §7 record (tests/synth.py). What a block
of samples costs at once (gradnav.estimation.matching.CHUNK) is the same for both lengths and
cancels in their difference; the difference over the added samples is the cost of one
sample of record.

Measured (this machine, numpy 2): 4.0 KB a sample before the Jacobians were formed a
block at a time (issue 11: 7 KB a sample of peak RSS in ``gradnav estimate``, 2.5 GB
for a 1 h record), 1.5 KB after. The bound, 2.5 KB, leaves 60 % for numpy's
temporaries to differ elsewhere and fails if the (n, 6, p) Jacobians of the smoothed
fit (~2 KB a sample alone) or of the whole-record fit came back whole.
"""

import gc
import tracemalloc

import pytest
from synth import paper_record

from gradnav.estimation.navconfig import phases_for
from gradnav.estimation.navigator import Navigator

BOUND = 2500.0
"""Bytes of traced memory a sample of record may add to the report's peak."""


def _peak(duration: float) -> tuple[int, int]:
    """(traced peak of ``result()`` in bytes, samples) for a synthetic record."""
    rec = paper_record(duration)
    n = len(rec.t)
    nav = Navigator(rec.config.replace(**phases_for(duration)))
    nav.push_many(rec.t, rec.specific_force)
    del rec
    gc.collect()
    tracemalloc.start()
    try:
        res = nav.result()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert res.primary == "smoothed" and not res.refused
    return peak, n


@pytest.fixture(scope="module")
def peaks():
    return _peak(60.0), _peak(120.0)


@pytest.mark.slow
def test_the_report_costs_a_bounded_amount_per_sample(peaks):
    (p1, n1), (p2, n2) = peaks
    per_sample = (p2 - p1) / (n2 - n1)
    assert 0 < per_sample < BOUND, f"{per_sample:.0f} B a sample"


@pytest.mark.slow
def test_the_report_is_linear_in_the_record(peaks):
    """Twice the record, at most ~twice the memory (a constant part makes it less)."""
    (p1, _), (p2, _) = peaks
    assert p2 < 2.1 * p1
