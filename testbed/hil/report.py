"""The reports of the testbed: the HIL results table and the PNG plots.

:func:`print_table` and :func:`write_plots` read a :class:`testbed.hil.loop.HilRun` (the run
read back from its files); each plot function below them takes plain arrays (so a plot
can be redrawn from ``report.json`` and the run files) and writes one titled figure with
labelled, unit-bearing axes that a reader can read at 100 %.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from rich.table import Table
from rich.text import Text

from gradnav.attitude import azimuth_error_arcmin, euler_from_mat_je, vertical_error_arcsec
from gradnav.bus.logs import log_frames
from gradnav.bus.profiles import FrameProfile
from gradnav.bus.receiver import Receiver
from gradnav.estimation.methods import METHODS
from gradnav.estimation.navconfig import load as load_config
from gradnav.model.errormodels import error_model
from gradnav.model.orientation import average_rotations
from gradnav.record import atomic_file, read_nav, read_npz
from gradnav.samples import Sample

if TYPE_CHECKING:
    from testbed.hil.loop import HilRun

#: What the paper reports for its §7 scenario (SPEC §4): text per quantity.
PAPER_FIGURES: dict[str, str] = {
    "delta_omega0": "~1e-10 s^-1",
    "rho": "~1e-8 m",
    "bias": "similar to U = 0",
    "vertical": "~1 arcsec",
    "azimuth": "units of arcmin",
    "single_azimuth": "units of degrees",
}
_PAPER_ACCURACY: dict[str, float] = {"rho": 1e-8}
"""The coefficients' figures of PAPER_FIGURES as numbers, for the convergence plot."""
PAPER_SCENARIO = "paper1993"


EOTVOS = 1e-9


def _plt():
    # start-up: matplotlib is heavy, imported only where it is used
    import matplotlib

    matplotlib.use("Agg")  # files only, no display
    # start-up: matplotlib is heavy, imported only where it is used
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.grid": True, "grid.alpha": 0.3,
                         "figure.dpi": 100, "savefig.dpi": 110})
    return plt


def savefig(plt, fig, path: Path) -> None:
    """Write a figure whole or not at all (its format from the name), then close it."""
    try:
        with atomic_file(path) as fh:
            fig.savefig(fh, format=path.suffix.lstrip(".") or None)
    finally:
        plt.close(fig)


def _save(plt, fig, path: Path, title: str) -> Path:
    """Title, lay out, write and close a figure; return its path."""
    fig.suptitle(title)
    fig.tight_layout()
    savefig(plt, fig, path)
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
    # start-up: matplotlib is heavy, imported only where it is used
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
    spare = list(axes.flat)[len(sources):]
    for ax in spare:
        ax.axis("off")
    handles, labels = next(iter(axes.flat)).get_legend_handles_labels()
    if spare:  # the legend in the grid's empty cell: clear of every axis label
        spare[0].legend(handles, labels, loc="center", fontsize=9)
        return _save(plt, fig, path, title or "Error budget")
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=9)
    fig.suptitle(title or "Error budget")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    savefig(plt, fig, path)
    return path


def live_errors(path: Path, *, t: ArrayLike, vertical: ArrayLike, azimuth: ArrayLike,
                sigma_vertical: ArrayLike, sigma_azimuth: ArrayLike,
                batch: dict[str, tuple[float, float]] | None = None, title: str = "") -> Path:
    """The live answers' errors against time, with their 1 sigma (log scales).

    Parameters
    ----------
    path : Path
        PNG file to write.
    t : array_like, shape (k,)
        The sample time each answer refers to, s.
    vertical, azimuth : array_like, shape (k,)
        Its errors, arcsec and arcmin (signed; NaN without an attitude).
    sigma_vertical, sigma_azimuth : array_like, shape (k,)
        Its stated 1 sigma, arcsec and arcmin.
    batch : dict of (float, float), optional
        Per batch method, its end-of-record errors (arcsec, arcmin), as dashed lines.
    title : str
        The figure's title.
    """
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for ax, err, sig, unit, col in ((axes[0], vertical, sigma_vertical, "arcsec", 0),
                                    (axes[1], np.abs(np.asarray(azimuth)), sigma_azimuth,
                                     "arcmin", 1)):
        ax.semilogy(t, err, ".", ms=2.5, label="|error| of the live answer")
        ax.semilogy(t, sig, "-", lw=1, label="its stated 1σ")
        for name, figs in (batch or {}).items():
            ax.axhline(abs(figs[col]), ls="--", lw=0.8, color="0.4")
            ax.annotate(f"{name} (batch, end)", (0, abs(figs[col])), fontsize=8,
                        xycoords=("axes fraction", "data"), va="bottom")
        ax.set_ylabel(f"{'vertical' if col == 0 else 'azimuth'} [{unit}]")
        ax.legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("sample time of the answer [s]")
    return _save(plt, fig, path, title)


def tilt(path: Path, *, t: ArrayLike, tilt_deg: ArrayLike, control_t: ArrayLike,
         engaged: ArrayLike, settle_s: float, title: str = "") -> Path:
    """The platform's true tilt against time, and when the controller was engaged."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(t, np.maximum(np.asarray(tilt_deg) * 3600, 1e-3), lw=1, label="true tilt")
    ax.set_ylabel("tilt [arcsec]")
    ax.set_xlabel("t [s]")
    off = ~np.asarray(engaged, dtype=bool)
    if off.any():
        ax.fill_between(control_t, 0, 1, where=off, transform=ax.get_xaxis_transform(),
                        color="tab:red", alpha=0.12, label="controller passive (no answer)")
    ax.axvline(settle_s, ls=":", color="0.4", label="settling ends")
    ax.legend(loc="upper right", fontsize=8)
    return _save(plt, fig, path, title)


# -- the results table ---------------------------------------------------------------


def results_rows(run: HilRun, method: str) -> list[tuple[str, str, str, str, str]]:
    """Rows (quantity, estimate, truth, error, paper's figure) for one method."""
    e = run.estimate
    m = e["methods"][method]
    err = e["errors"][method]
    tr = run.truth
    paper = Path(run.meta["scenario"]).stem == PAPER_SCENARIO
    fig = (lambda k: PAPER_FIGURES[k]) if paper else (lambda k: "")
    n = e["n_samples"]
    rows = []
    dw, dw_true = np.asarray(m["delta_omega0"]), np.asarray(tr["delta_omega0"])
    for i, axis in enumerate("xyz"):
        rows.append((f"Δω0 {axis} [s⁻¹]", f"{dw[i]:.4e}", f"{dw_true[i]:.4e}",
                     f"{err['delta_omega0'][i]:.1e}", fig("delta_omega0") if i == 0 else ""))

    model = error_model(e["error_model"], _rho_star(run.directory))
    rows += [(q, est, true, error, fig(key) if key else "")
             for q, est, true, error, key in model.rows(m, tr, err)]
    true_euler = euler_from_mat_je(tr["mat_je"][n - 1])
    rows.append(("roll [deg]", f"{m['roll_deg']:.6f}", f"{true_euler[2]:.6f}", "", ""))
    rows.append(("pitch [deg]", f"{m['pitch_deg']:.6f}", f"{true_euler[1]:.6f}", "", ""))
    rows.append(("vertical", "", "", f"{err['vertical_arcsec']:.2f}″", fig("vertical")))
    rows.append(("azimuth [deg]", f"{m['azimuth_deg']:.4f}", f"{true_euler[0]:.4f}",
                 f"{err['azimuth_arcmin']:.2f}′", fig("azimuth")))
    if "single_epoch_azimuth_rms_arcmin" in err:
        rows.append(("single C(t_i): azimuth", "", "",
                     f"{err['single_epoch_azimuth_rms_arcmin'] / 60:.2f}° RMS",
                     fig("single_azimuth")))
        rows.append(("single C(t_i): vertical", "", "",
                     f"{err['single_epoch_vertical_rms_arcsec']:.1f}″ RMS", ""))
    return rows


def print_table(run: HilRun, console) -> None:
    """The closing table: each estimate, its truth, its error, the paper's figure."""
    for method in run.estimate.get("methods", {}):
        title = METHODS.get(method).title or method
        tab = Table(title=f"{title}: {Path(run.meta['scenario']).name}, seed "
                    f"{run.meta['seed']}, {run.meta['duration_s']:.0f} s")
        for col in ("quantity", "estimate", "truth", "error", "paper"):
            tab.add_column(col, justify="left" if col == "quantity" else "right",
                           no_wrap=True)
        for row in results_rows(run, method):
            tab.add_row(*(Text(cell) for cell in row))  # "[m]" is not markup
        console.print(tab)
    for method, why in run.estimate.get("refused", {}).items():
        console.print(Text(f"{method} method refused: {why}"))
    if run.live:
        console.print(Text(live_text(run.live)))
    if not run.estimate:
        return
    h = run.estimate["health"]
    console.print(Text(f"bus: {h.get('received', 0)} frames received, {h.get('used', 0)} used, "
                  f"{h.get('missing_samples', 0)} samples missing; condition number "
                  f"{run.estimate['condition_number']:.3g}; branch: "
                  f"{run.estimate['branch_rule']}"))


def live_text(live: dict) -> str:
    """The live score in a few lines (:meth:`testbed.hil.dut.LiveScore.summary`)."""
    head = f"device under test ({live.get('dut')}): {live['verdict']}"
    if live["verdict"] != "answered":
        head += f": {live.get('why', '')}"
    lines = [head]
    if "device_error" in live:
        lines.append(f"  the device stopped: {live['device_error']}")
    if "first_answer_s" not in live:
        return "\n".join(lines)

    def at(key: str) -> str:
        v = live.get(key)
        return "never" if v is None else f"{v:.1f} s"

    if "first_attitude_s" in live:
        last = live["last"]
        lines += [
            f"  first answer {live['first_answer_s']:.2f} s, first attitude "
            f"{live['first_attitude_s']:.2f} s, azimuth within 10′ from "
            f"{at('time_to_10_arcmin_s')}, within 1′ from {at('time_to_1_arcmin_s')}",
            f"  last answer (t {last['t']:.2f} s): vertical {last['vertical_arcsec']:.3g}″ "
            f"(σ {last['sigma_vertical_arcsec']:.2g}″), azimuth {last['azimuth_arcmin']:+.3g}′ "
            f"(σ {last['sigma_azimuth_arcmin']:.2g}′)"]
    lines.append(
        f"  {live['answers']} answers ({live['answer_rate_hz'] or 0:.1f} Hz), "
        f"{live['missing_answers']} missing of {live['expected_answers']} due "
        f"({live['lost_on_the_bus']} lost on the bus); latency median "
        f"{live['latency_s']['median']:.2f} s, max {live['latency_s']['max']:.2f} s; "
        f"longest silence {live['longest_silence_s']:.2f} s, {live['silence_at_end_s']:.2f} s "
        "at the end")
    if "within_3_sigma" in live:
        w = live["within_3_sigma"]
        lines.append(f"  within 3σ: vertical {100 * w['vertical']:.0f} %, azimuth "
                     f"{100 * w['azimuth']:.0f} % of the answers; {live.get('hmi', 0)} "
                     f"hazardously misleading (over {live.get('hmi_sigma', 5):g}σ)")
    if live.get("ahead_of_data"):
        lines.append(f"  {live['ahead_of_data']} answers ahead of their data")
    if "tilt" in live and live["tilt"]["max_deg_after_settle"] is not None:
        tl = live["tilt"]
        lines.append(f"  platform tilt after {tl['settle_s']:g} s: max "
                     f"{tl['max_deg_after_settle'] * 3600:.3g}″, RMS "
                     f"{tl['rms_deg_after_settle'] * 3600:.3g}″; controller engaged "
                     f"{100 * tl['engaged_fraction']:.0f} % of the samples")
    return "\n".join(lines)


def pacing_warning(live: dict, sample_step: float) -> str | None:
    """One line when a paced world fell behind real time by more than a sample step."""
    p = live.get("pacing")
    if not p or not p.get("behind"):
        return None
    return (f"warning: the world ran up to {p['lateness_max_s']:.2f} s behind real time "
            f"(p50 {p['lateness_p50_s'] * 1e3:.1f} ms, p99 {p['lateness_p99_s'] * 1e3:.1f} ms; "
            f"{p['late_samples']} of {p['samples']} samples late by more than a "
            f"{sample_step * 1e3:g} ms step): the wall-clock latency is not a real-time figure")


# -- plots ------------------------------------------------------------------------------


def health_series(log: Path, profile: FrameProfile | str, sample_step: float,
                  every: int = 100) -> dict:
    """Replay a traffic log through a fresh receiver, snapshotting its counters.

    Returns
    -------
    dict of ndarray
        ``t`` sample time s, ``bus_load`` (0..1 over each stretch of ``every`` samples),
        ``sample_rate`` Hz of sample time, ``missing`` and ``rejected`` cumulative.
    """
    rx = Receiver(profile, sample_step=sample_step)
    rows = []
    for ev in rx.iter(log_frames(log)):
        if isinstance(ev, Sample) and (not rows or ev.index % every == 0):
            st = rx.stats
            rows.append((ev.t, st.bus_time_s, st.samples, st.missing_samples,
                         st.rejected_total))
    a = np.array(rows, dtype=float)
    dt = np.diff(a[:, 0])
    dt[dt <= 0] = np.nan
    return {
        "t": a[1:, 0],
        "bus_load": np.diff(a[:, 1]) / dt,
        "sample_rate": np.diff(a[:, 2]) / dt,
        "missing": a[1:, 3],
        "rejected": a[1:, 4],
    }


def write_plots(run: HilRun) -> list[Path]:
    """Write the report's PNGs into the run directory; return their paths."""
    d, h, tr, e = run.directory, run.history, run.truth, run.estimate
    name = f"{Path(run.meta['scenario']).name}, seed {run.meta['seed']}"
    paths: list[Path] = []
    mat_true = tr["mat_je"]
    h_step = float(tr["t"][1] - tr["t"][0])
    if "paper.epoch_t" in h:
        et = h["paper.epoch_t"]
        idx = np.rint((et - tr["t"][0]) / h_step).astype(int)
        single_v = vertical_error_arcsec(h["paper.epoch_mat_je"], mat_true[idx])
        single_a = azimuth_error_arcmin(h["paper.epoch_mat_je"], mat_true[idx])
        i_ref = int(round((float(h["paper.t_ref"]) - tr["t"][0]) / h_step))
        cstar = h["paper.epoch_cstar"]
        avg = np.array([average_rotations(cstar[: k + 1]) for k in range(len(cstar))])
        avg_v = vertical_error_arcsec(avg, mat_true[i_ref])
        avg_a = azimuth_error_arcmin(avg, mat_true[i_ref])
        whole = {name: (e["errors"][name]["vertical_arcsec"],
                        e["errors"][name]["azimuth_arcmin"])
                 for name in e["errors"] if f"{name}.epoch_t" not in h}
        paths.append(attitude_errors(
            d / "attitude_error.png", epoch_t=et, single_vertical=single_v,
            single_azimuth=single_a, averaged_t=et, averaged_vertical=avg_v,
            averaged_azimuth=avg_a, whole_record=whole,
            title=f"Attitude error: single epochs and the running average of C* ({name})"))
        lam = h["paper.epoch_eigenvalues"]

        ref = np.linalg.eigvalsh(load_config(d / "run" / "nav.toml").t_j)
        paths.append(eigen_gaps(
            d / "eigen_gaps.png", t=et, eigenvalues=lam, reference=ref,
            title=f"Eigenvalue gaps of T_E* over the averaging phase ({name})"))
    if "paper.steps_t" in h:
        theta = h["paper.steps_theta"]
        dw_err = theta[:, :3] - tr["delta_omega0"]

        model = error_model(e["error_model"], _rho_star(d))
        c_err = np.array([model.coefficient_errors(th[3:3 + model.n_params], tr)
                          for th in theta])
        c_label, c_unit = model.symbol, model.unit
        paper_c = _PAPER_ACCURACY.get(model.paper_figure)
        # one point per refinement; x is the refinement's position in the sequence,
        # labelled by its segment's end time
        paths.append(convergence(
            d / "convergence.png", t=np.arange(1, len(theta) + 1), delta_omega0_error=dw_err,
            coefficient_error=c_err, coefficient_label=c_label, coefficient_unit=c_unit,
            segment_ends=h["paper.steps_t"],
            paper=(1e-10, paper_c) if paper_c else None,
            title=f"Convergence of the paper's linearize-and-refine matching ({name})"))
    live_file = d / "live.npz"
    if live_file.exists():
        lv = read_npz(live_file)
        if len(lv.get("answer.t", ())) and np.isfinite(lv["answer.azimuth_arcmin"]).any():
            batch = {m: (x["vertical_arcsec"], x["azimuth_arcmin"])
                     for m, x in e.get("errors", {}).items() if m == e.get("method")}
            paths.append(live_errors(
                d / "live_error.png", t=lv["answer.t"], vertical=lv["answer.vertical_arcsec"],
                azimuth=lv["answer.azimuth_arcmin"],
                sigma_vertical=lv["answer.sigma_vertical_arcsec"],
                sigma_azimuth=lv["answer.sigma_azimuth_arcmin"], batch=batch,
                title=f"The live answer of the device under test ({run.live.get('dut')}, "
                      f"{name})"))
        if "control.t" in lv:
            paths.append(tilt(
                d / "tilt.png", t=lv["truth.t"], tilt_deg=lv["truth.tilt_deg"],
                control_t=lv["control.t"], engaged=lv["control.engaged"],
                settle_s=float(run.live.get("tilt", {}).get("settle_s", 0.0)),
                title=f"Closed loop: the platform's true tilt ({name})"))
    if not e:
        return paths
    hs = health_series(run.traffic, run.meta["profile"], h_step)
    paths.append(bus_health(
        d / "bus_health.png", t=hs["t"], bus_load=hs["bus_load"],
        sample_rate=hs["sample_rate"], missing=hs["missing"], rejected=hs["rejected"],
        title=f"CAN bus load and sample health, {run.meta['interface']} ({name})"))
    return paths


def _rho_star(d: Path) -> np.ndarray:
    return np.asarray(read_nav(d / "run" / "nav.toml")["sensors"]["arms_m"])
