"""Estimation from a record: the navigator, its methods and their uncertainty.

=======================  ===========================================================
module                   what
=======================  ===========================================================
:mod:`.navconfig`        what the navigator is told (``nav.toml``), never the truth
:mod:`.matching`         invariant matching (§4): Delta omega0 and the coefficients
:mod:`.sigma`            one-sigma uncertainties, unexcited combinations
:mod:`.methods`          the method protocol and registry; the paper's scheme and the
                         whole-record fit
:mod:`.smoother`         the smoothed fit: rate walk, coefficients and attitude together
:mod:`.rest`             levelling at rest from newtonmeter 0
:mod:`.navigator`        the end-to-end batch estimator (readings -> methods -> result)
=======================  ===========================================================
"""
