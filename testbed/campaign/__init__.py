"""Campaigns: many end-to-end runs of one scenario on Dask, stored as they finish.

=========================  =========================================================
module                     what
=========================  =========================================================
:mod:`.runner`             the grid, the store, the runs on Dask, the summary
=========================  =========================================================
"""
