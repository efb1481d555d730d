"""A suite's verdicts for a person and for CI: the console table, JUnit XML, one HTML page.

* :func:`verdict_table`: a rich table, a row per case and requirement.
* :func:`write_junit`: ``junit.xml``, the JUnit XML CI systems read: a ``testsuite`` per
  case and a ``testcase`` per requirement (``classname`` the suite and case, ``name``
  the requirement); a fail is a ``failure``, an inconclusive verdict a ``skipped``
  (type ``inconclusive``: not verified), a run that failed an ``error``; the measured
  value, threshold and margin in the message and in ``properties``.
* :func:`write_html`: ``index.html``, one self-contained page: the summary, a table per
  case, and per case a figure of the error and sigma of every answer against time and
  the status timeline, embedded as PNG data URIs (no other file is needed).
"""

from __future__ import annotations

import base64
import html
import io
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.table import Table
from rich.text import Text

from gradnav import __version__
from gradnav.solution import NavStatus
from testbed.verify.requirements import FAIL, INCONCLUSIVE, PASS, Verdict

if TYPE_CHECKING:
    from testbed.verify.runner import CaseResult, SuiteResult

__all__ = ["case_figure", "verdict_table", "write_html", "write_junit"]

_STYLE = {PASS: "green", FAIL: "bold red", INCONCLUSIVE: "yellow"}


def _measured(v: Verdict) -> str:
    m = v.measured
    if m is None:
        return "–"
    if isinstance(m, str):
        return m
    return f"{m:.4g}{(' ' + v.unit) if v.unit else ''}"


def _margin(v: Verdict) -> str:
    if v.margin is None or not math.isfinite(v.margin):
        return ""
    return f"{v.margin:+.3g}{(' ' + v.unit) if v.unit else ''}"


def verdict_table(result: SuiteResult) -> Table:
    """The verdict table: case, requirement, verdict, measured, threshold, margin."""
    tab = Table(title=f"{result.suite.name}: {len(result.cases)} cases, device "
                f"{result.dut}, {result.interface} bus ({result.wall_s:.0f} s)")
    for col in ("case", "requirement", "verdict", "measured", "threshold", "margin"):
        tab.add_column(col, justify="right" if col in ("measured", "margin") else "left",
                       no_wrap=col != "threshold")
    for c in result.cases:
        for i, v in enumerate(c.verdicts):
            tab.add_row(Text(c.case.name if i == 0 else ""), Text(v.requirement),
                        Text(v.verdict, style=_STYLE[v.verdict]), Text(_measured(v)),
                        Text(v.threshold), Text(_margin(v)),
                        end_section=i == len(c.verdicts) - 1)
    return tab


def write_junit(result: SuiteResult, path: Path) -> Path:
    """``junit.xml``: a testsuite per case, a testcase per requirement (module docstring)."""
    root = ET.Element("testsuites", name=result.suite.name)
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for c in result.cases:
        wall = sum(r.get("wall_s", 0.0) for r in c.runs)
        errored = all(r["error"] for r in c.runs)
        counts = {"tests": len(c.verdicts), "failures": 0, "errors": 0, "skipped": 0}
        suite = ET.SubElement(root, "testsuite", name=f"{result.suite.name}.{c.case.name}",
                              time=f"{wall:.3f}", timestamp="", hostname="")
        props = ET.SubElement(suite, "properties")
        seeds = ",".join(map(str, c.case.seeds))
        for k, v in (("scenario", c.case.scenario.name), ("seeds", seeds),
                     ("faults", ";".join(c.case.faults)), ("dut", result.dut),
                     ("interface", result.interface), ("gradnav", __version__)):
            ET.SubElement(props, "property", name=k, value=v)
        for v in c.verdicts:
            tc = ET.SubElement(suite, "testcase", name=v.requirement,
                               classname=f"{result.suite.name}.{c.case.name}",
                               time=f"{wall / max(len(c.verdicts), 1):.3f}")
            msg = (f"{v.verdict}: measured {_measured(v)}, required {v.threshold or '–'}, "
                   f"margin {_margin(v) or '–'}: {v.detail}")
            if v.verdict == FAIL:
                ET.SubElement(tc, "failure", message=msg, type="requirement").text = msg
                counts["failures"] += 1
            elif v.verdict == INCONCLUSIVE and errored:
                ET.SubElement(tc, "error", message=msg, type="run failed").text = msg
                counts["errors"] += 1
            elif v.verdict == INCONCLUSIVE:
                ET.SubElement(tc, "skipped", message=msg, type="inconclusive").text = msg
                counts["skipped"] += 1
            else:
                ET.SubElement(tc, "system-out").text = msg
            tp = ET.SubElement(tc, "properties")
            for k, val in (("verdict", v.verdict), ("measured", _measured(v)),
                           ("threshold", v.threshold), ("margin", _margin(v))):
                ET.SubElement(tp, "property", name=k, value=val)
        for k, n in counts.items():
            suite.set(k, str(n))
            totals[k] += n
    for k, n in totals.items():
        root.set(k, str(n))
    root.set("time", f"{result.wall_s:.3f}")
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path


def case_figure(c: CaseResult) -> bytes | None:
    """PNG: per seed, |error| and sigma against time (vertical, azimuth) and the status."""
    runs = [r for r in c.runs if r["series"] and len(r["series"].get("t", ()))]
    if not runs:
        return None
    # start-up: matplotlib is heavy, imported only where it is used
    import matplotlib

    matplotlib.use("Agg")
    # start-up: matplotlib is heavy, imported only where it is used
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8.5, 6.6), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 1.4]})
    for j, r in enumerate(runs):
        s = r["series"]
        col = f"C{j % 10}"
        lab = f"seed {r['seed']}"
        for ax, err, sig, unit in ((axes[0], s["vertical_arcsec"], s["sigma_vertical_arcsec"],
                                    "vertical [″]"),
                                   (axes[1], np.abs(s["azimuth_arcmin"]),
                                    s["sigma_azimuth_arcmin"], "azimuth [′]")):
            ax.semilogy(s["t"], err, ".", ms=2.5, color=col, label=f"|error|, {lab}")
            ax.semilogy(s["t"], np.where(np.isfinite(sig), sig, np.nan), "-", lw=1,
                        color=col, alpha=0.6, label=f"stated 1σ, {lab}")
            ax.set_ylabel(unit)
        hmi = s.get("hmi")
        if hmi is not None and np.any(hmi):
            axes[1].semilogy(s["t"][hmi], np.abs(s["azimuth_arcmin"][hmi]), "x", color="red",
                             ms=4, label="over 5σ (HMI)")
        axes[2].step(s["arrival_t"], s["status"] + 0.08 * j, where="post", color=col, lw=1.2)
    for t0 in runs[0]["onsets"]:
        for ax in axes:
            ax.axvline(t0, color="tab:red", ls=":", lw=1)
    for t0 in runs[0]["returns"]:
        for ax in axes:
            ax.axvline(t0, color="tab:green", ls="--", lw=1)
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[2].set_yticks([int(x) for x in NavStatus])
    axes[2].set_yticklabels([x.name.lower() for x in NavStatus], fontsize=7)
    axes[2].set_ylabel("status")
    axes[2].set_xlabel("sample time [s] (dotted: a newtonmeter froze or fell silent; "
                       "dashed: the data came back)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{c.case.name}: {c.case.scenario.name}, {c.verdict}")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; font-size: 0.9em; }
th { background: #f0f0f0; }
td.pass { color: #0a0; font-weight: bold; } td.fail { color: #c00; font-weight: bold; }
td.inconclusive { color: #b80; font-weight: bold; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; }
"""


def write_html(result: SuiteResult, path: Path) -> Path:
    """``index.html``: one self-contained page (module docstring)."""
    e = html.escape
    counts = result.counts()
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{e(result.suite.name)}: verdicts</title><style>{_CSS}</style></head><body>",
             f"<h1>{e(result.suite.name)}</h1>",
             f"<p>{e(result.suite.description)}</p>" if result.suite.description else "",
             f"<p>Device under test: <b>{e(result.dut)}</b>, bus {e(result.interface)}; "
             f"{len(result.cases)} cases, {counts[PASS]} requirements passed, {counts[FAIL]} "
             f"failed, {counts[INCONCLUSIVE]} inconclusive; {result.wall_s:.0f} s; gradnav "
             f"{e(__version__)}.</p>",
             "<h2>Cases</h2><table id='summary'><tr><th>case</th><th>scenario</th>"
             "<th>seeds</th><th>verdict</th><th>failed</th></tr>"]
    for c in result.cases:
        failed = ", ".join(v.requirement for v in c.verdicts if v.verdict == FAIL)
        parts.append(f"<tr><td><a href='#{e(c.case.name)}'>{e(c.case.name)}</a></td>"
                     f"<td>{e(c.case.scenario.name)}</td>"
                     f"<td>{e(', '.join(map(str, c.case.seeds)))}</td>"
                     f"<td class='{c.verdict}' data-case='{e(c.case.name)}'>{c.verdict}</td>"
                     f"<td>{e(failed)}</td></tr>")
    parts.append("</table>")
    for c in result.cases:
        parts.append(f"<h2 id='{e(c.case.name)}'>{e(c.case.name)}: {c.verdict}</h2>")
        desc = c.case.description or ""
        faults = "; ".join(c.case.faults) or "none"
        parts.append(f"<p>{e(desc)} Scenario {e(c.case.scenario.name)}, seeds "
                     f"{e(', '.join(map(str, c.case.seeds)))}, duration "
                     f"{c.case.duration if c.case.duration is not None else 'the scenario’s'} s, "
                     f"faults: {e(faults)}.</p>")
        errors = [f"seed {r['seed']}: {r['error']}" for r in c.runs if r["error"]]
        if errors:
            parts.append(f"<p><b>Runs that failed:</b> {e('; '.join(errors))}</p>")
        parts.append("<table class='case'><tr><th>requirement</th><th>verdict</th>"
                     "<th>measured</th><th>threshold</th><th>margin</th><th>detail</th></tr>")
        for v in c.verdicts:
            parts.append(f"<tr><td>{e(v.requirement)}</td><td class='{v.verdict}'>{v.verdict}"
                         f"</td><td class='num'>{e(_measured(v))}</td><td>{e(v.threshold)}</td>"
                         f"<td class='num'>{e(_margin(v))}</td><td>{e(v.detail)}</td></tr>")
        parts.append("</table>")
        png = case_figure(c)
        if png is not None:
            uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
            parts.append(f"<img alt='{e(c.case.name)}: error, sigma and status against time' "
                         f"src='{uri}'>")
    parts.append("</body></html>")
    path.write_text("\n".join(p for p in parts if p), encoding="utf-8")
    return path


def to_json(result: SuiteResult) -> dict[str, Any]:
    """``verdicts.json``: every verdict, per case and per seed."""
    return {"suite": result.suite.name, "file": str(result.suite.path), "dut": result.dut,
            "interface": result.interface, "wall_s": result.wall_s,
            "passed": result.passed, "counts": result.counts(),
            "cases": [{"name": c.case.name, "verdict": c.verdict,
                       "verdicts": [v.to_dict() for v in c.verdicts],
                       "seeds": {str(s): [v.to_dict() for v in vs]
                                 for s, vs in c.per_seed.items()},
                       "runs": [{"seed": r["seed"], "error": r["error"],
                                 "wall_s": r.get("wall_s"), "directory": r.get("directory"),
                                 "verdict": r["live"].get("verdict"),
                                 "why": r["live"].get("why")} for r in c.runs]}
                      for c in result.cases]}
