"""Campaigns: many end-to-end runs of one scenario on Dask, stored as they finish.

A campaign is the grid of the varied scenario parameters (``--vary NAME=SPEC``, the
cartesian product of every ``--vary``) times the seeds ``0 .. runs - 1``: run ``k`` of a
grid point has seed ``k``, exactly as ``testbed hil SCENARIO --seed k`` with the same
duration and the point's values. Each run goes end to end: the world, its frames through
python-can's in-process virtual bus, the navigator (:func:`testbed.hil.loop.run_hil`).

The runs are dask.distributed tasks: a :class:`~distributed.LocalCluster` on this machine
by default, or any running cluster given by its scheduler address (``dask scheduler`` and
``dask worker``). Dask retries a run whose worker died (its ``allowed-failures``); a run
that fails in Python is a row with ``status = "failed"`` and its one-line ``error``, and
the campaign goes on.

The store, ``DIR/``:

``campaign.json``
    what the campaign is (scenario and its hash, runs, duration, the ``--vary`` specs);
    running the same command again resumes it, a different one is refused;
``runs/p<point>-s<seed>.parquet``
    one file per finished run, one row (:data:`~testbed.campaign.store.BASE_COLUMNS`
    plus, per method ``M``, ``M.<error>`` and ``M.sigma.<quantity>``, and
    ``vary.<name>`` per varied parameter), written atomically; the folder is a Parquet
    dataset that pandas, polars or DuckDB read (``pandas.read_parquet(DIR / "runs")``).

=========================  =========================================================
module                     what
=========================  =========================================================
:mod:`.grid`               what varies (``--vary``), the grid and its runs
:mod:`.store`              the store: ``campaign.json``, one Parquet row per run
:mod:`.runner`             one run on a worker, and the campaign on Dask
:mod:`.summary`            medians, percentiles and worst errors, plots
=========================  =========================================================
"""
