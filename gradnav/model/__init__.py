"""The measurement model and its numerics: what the newtonmeter readings mean.

=======================  ===========================================================
module                   what
=======================  ===========================================================
:mod:`.tensor`           N, omega_dot*, T_E* and the invariants (paper (3.1)–(4.1))
:mod:`.quadrature`       Newton–Cotes integration of omega_dot*, bridges over gaps
:mod:`.kinematics`       the attitude increment from sampled angular acceleration (§6)
:mod:`.orientation`      C = V'W from the tensor's eigenvectors, branches, averaging (§5)
:mod:`.errormodels`      the linear error models N* = N + sum Q_j c_j (registry)
=======================  ===========================================================

Pure numpy/scipy; nothing here estimates (:mod:`gradnav.estimation`) or knows a bus.
"""
