"""Plots of a hardware-in-the-loop run, as PNG files a reader can read at 100 %.

Each function takes plain arrays (so the plots can be redrawn from ``report.json`` and
the run files) and writes one titled figure with labelled, unit-bearing axes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

EOTVOS = 1e-9


def _plt():
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.grid": True, "grid.alpha": 0.3,
                         "figure.dpi": 100, "savefig.dpi": 110})
    return plt


def _save(plt, fig, path: Path, title: str) -> Path:
    """Title, lay out, write and close a figure; return its path."""
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def attitude_errors(path: Path, *, epoch_t: ArrayLike, single_vertical: ArrayLike,
                    single_azimuth: ArrayLike, averaged_t: ArrayLike,
                    averaged_vertical: ArrayLike, averaged_azimuth: ArrayLike,
                    whole_record: dict[str, tuple[float, float]] | None = None,
                    title: str = "") -> Path:
    """Vertical (arcsec) and azimuth (arcmin) errors against time, single and averaged.

    Parameters
    ----------
    path : Path
        PNG file to write.
    epoch_t : array_like, shape (k,)
        Epoch times, s.
    single_vertical, single_azimuth : array_like, shape (k,)
        Errors of each single-epoch C(t_i): arcsec, arcmin (signed azimuth).
    averaged_t, averaged_vertical, averaged_azimuth : array_like, shape (m,)
        Errors of the running average of C*_i, against the end of the averaging.
    whole_record : dict of (float, float), optional
        Per whole-record method, its vertical (arcsec) and azimuth (arcmin) errors,
        drawn as horizontal lines.
    title : str
        Figure title (a default otherwise).
    """
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    panels = ((ax1, single_vertical, averaged_vertical, "vertical error [arcsec]"),
              (ax2, single_azimuth, averaged_azimuth, "|azimuth error| [arcmin]"))
    for k, (ax, single, averaged, label) in enumerate(panels):
        ax.semilogy(epoch_t, np.abs(single), ".", ms=4, color="0.55",
                    label="single epoch C(t_i)")
        ax.semilogy(averaged_t, np.abs(averaged), "-", color="C0", lw=2,
                    label="running average of C* (paper)")
        for j, (name, errs) in enumerate((whole_record or {}).items()):
            ax.axhline(abs(errs[k]), color=("C3", "C2", "C4")[j % 3], ls="--",
                       label=f"{name.replace('_', ' ')}: {abs(errs[k]):.2f}")
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=9)
    ax2.set_xlabel("time [s] (averaging from t*)")
    return _save(plt, fig, path, title or "Attitude error against the truth")


def convergence(path: Path, *, t: ArrayLike, delta_omega0_error: ArrayLike,
                coefficient_error: ArrayLike, coefficient_label: str,
                coefficient_unit: str, segment_ends: ArrayLike | None = None,
                paper: tuple[float, float] | None = None, title: str = "") -> Path:
    """|Error| of Delta omega0 and of the coefficients after each refinement.

    Parameters
    ----------
    path : Path
        PNG file to write.
    t : array_like, shape (k,)
        Refinement number (1..k).
    delta_omega0_error : array_like, shape (k, 3)
        s^-1.
    coefficient_error : array_like, shape (k, m)
        In ``coefficient_unit``.
    coefficient_label, coefficient_unit : str
        Symbol and unit of the coefficients (``"ρ"``, ``"m"``).
    segment_ends : array_like, shape (k,), optional
        End time of the data segment each refinement used, s: segments are shaded
        and labelled.
    paper : (float, float), optional
        The paper's figures for both, drawn as reference lines.
    title : str
        Figure title (a default otherwise).
    """
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    d = np.abs(np.asarray(delta_omega0_error, float))
    c = np.abs(np.asarray(coefficient_error, float))
    for i, axis in enumerate("xyz"):
        ax1.semilogy(t, d[:, i], "o-", ms=4, label=f"{axis}")
    for j in range(c.shape[1]):
        ax2.semilogy(t, c[:, j], "o-", ms=4, label=f"{coefficient_label}{j + 1}"
                     if c.shape[1] <= 3 else None)
    if paper is not None:
        ax1.axhline(paper[0], color="k", ls=":", label="paper")
        ax2.axhline(paper[1], color="k", ls=":", label="paper")
    ax1.set_title("initial-rate error |Δω0|")
    ax1.set_ylabel("|Δω0 error| [s⁻¹]")
    ax2.set_title(f"coefficient error |{coefficient_label}|")
    ax2.set_ylabel(f"|error| [{coefficient_unit}]")
    if segment_ends is not None:
        ends = np.asarray(segment_ends, float)
        tt = np.asarray(t, float)
        for k, end in enumerate(np.unique(ends)):
            sel = tt[ends == end]
            for ax in (ax1, ax2):
                if k % 2:
                    ax.axvspan(sel[0] - 0.5, sel[-1] + 0.5, color="0.9", zorder=0)
                ax.annotate(f"data to\n{end:.0f} s", (sel.mean(), 0.02),
                            xycoords=("data", "axes fraction"), ha="center", va="bottom",
                            fontsize=8, color="0.3")
    from matplotlib.ticker import MaxNLocator

    for ax in (ax1, ax2):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("refinement (data up to the segment end shown)")
        ax.legend(fontsize=9)
    return _save(plt, fig, path, title or "Convergence of the invariant matching")


def eigen_gaps(path: Path, *, t: ArrayLike, eigenvalues: ArrayLike,
               reference: ArrayLike | None = None, title: str = "") -> Path:
    """Gaps between the ordered eigenvalues of T_E*, in eotvos, against time.

    Parameters
    ----------
    path : Path
        PNG file to write.
    t : array_like, shape (k,)
        s.
    eigenvalues : array_like, shape (k, 3)
        Ascending eigenvalues of T_E*, s^-2.
    reference : array_like, shape (3,), optional
        Eigenvalues of the navigator's T_J, s^-2.
    title : str
        Figure title (a default otherwise).
    """
    plt = _plt()
    lam = np.asarray(eigenvalues, float) / EOTVOS
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax1.plot(t, lam[:, 1] - lam[:, 0], ".", ms=2, color="C0", label="T_E* samples")
    ax2.plot(t, lam[:, 2] - lam[:, 1], ".", ms=2, color="C1", label="T_E* samples")
    if reference is not None:
        ref = np.sort(np.asarray(reference, float)) / EOTVOS
        ax1.axhline(ref[1] - ref[0], color="k", ls="--", label="T_J")
        ax2.axhline(ref[2] - ref[1], color="k", ls="--", label="T_J")
    ax1.set_ylabel("λ2 − λ1 [E]")
    ax1.set_title("horizontal gap: what azimuth is observed through")
    ax2.set_ylabel("λ3 − λ2 [E]")
    for ax in (ax1, ax2):
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    ax2.set_xlabel("time [s]")
    for ax in (ax1, ax2):
        ax.legend(fontsize=9, loc="upper right")
    return _save(plt, fig, path, title or "Eigenvalue gaps of the estimated tensor T_E*")


def bus_health(path: Path, *, t: ArrayLike, bus_load: ArrayLike, sample_rate: ArrayLike,
               missing: ArrayLike, rejected: ArrayLike, title: str = "") -> Path:
    """Bus load, sample rate and the receiver's loss counters against time.

    Parameters
    ----------
    path : Path
        PNG file to write.
    t : array_like, shape (k,)
        Time of each snapshot, s (sample time).
    bus_load : array_like, shape (k,)
        Fraction of the bus busy, 0..1.
    sample_rate : array_like, shape (k,)
        Samples per second of sample time.
    missing, rejected : array_like, shape (k,)
        Cumulative missing samples and rejected frames.
    title : str
        Figure title (a default otherwise).
    """
    plt = _plt()
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    load = 100 * np.asarray(bus_load, float)
    ax1.plot(t, load, color="C0")
    ax1.set_ylabel("bus load [%]")
    ax1.set_ylim(0, max(5.0, 1.3 * float(np.nanmax(load, initial=0.0))))
    ax2.plot(t, sample_rate, color="C2")
    ax2.set_ylabel("sample rate [Hz]")
    ax3.step(t, missing, where="post", color="C3", lw=2, label="missing samples")
    ax3.step(t, rejected, where="post", color="C1", ls="--", label="rejected frames")
    ax3.set_ylabel("count (cumulative)")
    ax3.set_xlabel("sample time [s]")
    ax3.legend(fontsize=9)
    ax3.set_ylim(bottom=-0.5, top=max(5.0, 1.2 * float(np.max([*missing, *rejected, 0]))))
    return _save(plt, fig, path, title or "CAN bus load and sample health")


def campaign_histograms(path: Path, *, errors: dict[str, dict[str, ArrayLike]],
                        title: str = "") -> Path:
    """Histograms of each method's vertical and azimuth errors over a campaign.

    Parameters
    ----------
    path : Path
        PNG file to write.
    errors : dict
        ``{method: {"vertical_arcsec": (n,), "azimuth_arcmin": (n,)}}``, absolute errors.
    title : str
        Figure title.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, key, label in ((axes[0], "vertical_arcsec", "vertical error [arcsec]"),
                           (axes[1], "azimuth_arcmin", "|azimuth error| [arcmin]")):
        vals = {m: np.abs(np.asarray(e[key], float)) for m, e in errors.items()}
        vals = {m: v[np.isfinite(v) & (v > 0)] for m, v in vals.items()}
        allv = np.concatenate([v for v in vals.values() if len(v)] or [np.ones(1)])
        # log-spaced bins: the methods differ by orders of magnitude
        bins = np.logspace(np.log10(allv.min()) - 0.05, np.log10(allv.max()) + 0.05, 30)
        for j, (m, v) in enumerate(vals.items()):
            if len(v):
                ax.hist(v, bins=bins, histtype="step", lw=1.8, color=f"C{j}",
                        label=f"{m.replace('_', ' ')} (median {np.median(v):.3g})")
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.legend(fontsize=9)
    return _save(plt, fig, path, title or "Error distributions")


def error_vs_parameter(path: Path, *, x: ArrayLike, parameter: str,
                       errors: dict[str, dict[str, ArrayLike]], log: bool = False,
                       tolerance: dict[str, float] | None = None, title: str = "") -> Path:
    """Each method's errors against a varied parameter: every run and the median.

    Parameters
    ----------
    path : Path
        PNG file to write.
    x : array_like, shape (n,)
        The parameter's value in each run.
    parameter : str
        Its name (the x label).
    errors : dict
        ``{method: {"vertical_arcsec": (n,), "azimuth_arcmin": (n,)}}``.
    log : bool
        Log-log axes (a dose swept over decades).
    tolerance : dict, optional
        ``{"vertical_arcsec": 1.0, "azimuth_arcmin": 1.0}``: horizontal lines.
    title : str
        Figure title.
    """
    plt = _plt()
    x = np.asarray(x, float)
    levels = np.unique(x)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, key, label in ((axes[0], "vertical_arcsec", "vertical error [arcsec]"),
                           (axes[1], "azimuth_arcmin", "|azimuth error| [arcmin]")):
        for j, (m, e) in enumerate(errors.items()):
            v = np.abs(np.asarray(e[key], float))
            ax.plot(x, v, ".", color=f"C{j}", alpha=0.35, ms=4)
            med = [np.nanmedian(v[x == lv]) for lv in levels]
            ax.plot(levels, med, "-o", color=f"C{j}", lw=1.8, ms=4,
                    label=f"{m.replace('_', ' ')} (median)")
        if tolerance and key in tolerance:
            ax.axhline(tolerance[key], color="k", ls=":", lw=1, label="tolerance")
        ax.set_yscale("log")
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(parameter)
        ax.set_ylabel(label)
        ax.legend(fontsize=9)
    return _save(plt, fig, path, title or f"Error against {parameter}")


def budget(path: Path, *, curves: dict[str, dict[str, tuple]], units: dict[str, str],
           tolerance: dict[str, float], title: str = "") -> Path:
    """The error budget: per source, each method's median errors against the dose.

    Parameters
    ----------
    path : Path
        PNG file to write.
    curves : dict
        ``{method: {source: (doses (k,), {"vertical_arcsec": {"medians": (k,)},
        "azimuth_arcmin": {"medians": (k,)}})}}``.
    units : dict
        The dose unit of each source.
    tolerance : dict
        ``{"vertical_arcsec": 1.0, "azimuth_arcmin": 1.0}``: the horizontal line.
    title : str
        Figure title.
    """
    plt = _plt()
    sources = list(dict.fromkeys(s for per in curves.values() for s in per))
    cols = min(4, max(1, len(sources)))
    rows = -(-len(sources) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax, src in zip(axes.flat, sources, strict=False):
        for j, (m, per) in enumerate(curves.items()):
            if src not in per:
                continue
            doses, errs = per[src]
            ax.loglog(doses, errs["vertical_arcsec"]["medians"], "-o", color=f"C{j}", ms=3,
                      label=f"{m.replace('_', ' ')}: vertical [″]")
            ax.loglog(doses, errs["azimuth_arcmin"]["medians"], "--s", color=f"C{j}", ms=3,
                      label=f"{m.replace('_', ' ')}: azimuth [′]")
        ax.axhline(tolerance["vertical_arcsec"], color="k", ls=":", lw=1)
        ax.set_title(src, fontsize=10)
        ax.set_xlabel(f"dose [{units.get(src) or '1'}]")
        ax.set_ylabel("median error")
    for ax in list(axes.flat)[len(sources):]:
        ax.axis("off")
    handles, labels = next(iter(axes.flat)).get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=9,
               bbox_to_anchor=(0.5, 0.0))
    fig.subplots_adjust(bottom=0.12)
    return _save(plt, fig, path, title or "Error budget")
