"""The README's results table is what the code measures, at the precision it prints.

The U = 0 and biases rows (every method, median and worst over seeds 0-9 of the 150 s
§7 scenario) are recomputed here through the world and the navigator, as
``make paper-table`` computes them; each printed figure must equal the measured one
to within half a unit of its last printed digit. A change that moves the results fails
here until the README's table is regenerated.
"""

import re
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np
import pytest
from _support import ROOT

from gradnav.estimation.papertable import CASE_BY_NAME

README = (ROOT / "README.md").read_text()
SCENARIO = ROOT / "models" / "paper1993.xml"
SEEDS = range(10)
#: README row label -> the paper-table case; README method -> registered method name.
CASES = {"U = 0": "U=0", "biases (±1e-6 m/s²)": "biases"}
METHODS = {"paper's": "paper", "whole record": "whole_record", "smoothed": "smoothed"}
#: README columns (after case and method) -> the per-run error key.
COLUMNS = ("dw0", "coef", "vertical_arcsec", "azimuth_arcmin")


def readme_rows() -> dict[tuple[str, str], list[str]]:
    """{(case, method): [cell, ...]} of the results table."""
    rows, case = {}, None
    table = README[README.index("| case | method | Δω0"):]
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        case = cells[0] or case
        if case in CASES and cells[1] in METHODS:
            rows[(CASES[case], METHODS[cells[1]])] = cells[2:6]
    return rows


def one(job):
    case_name, seed = job
    from gradnav.estimation.papertable import evaluate
    from testbed.world.simulation import simulate

    case = CASE_BY_NAME[case_name]
    run = simulate(SCENARIO, seed=seed, overrides=case.overrides or None)
    return case_name, evaluate(case, run.t, run.specific_force, run.truth, run.nav)


def printed(cell: str) -> list[tuple[float, float]]:
    """(value, half a unit of its last digit) for each number of a ``med / worst`` cell."""
    out = []
    for num in re.findall(r"[0-9.]+(?:e-?\d+)?", cell):
        mant, _, exp = num.partition("e")
        decimals = len(mant.partition(".")[2])
        out.append((float(num), 0.5 * 10.0 ** (-decimals + (int(exp) if exp else 0))))
    return out


def test_parser_reads_the_printed_precision():
    assert printed("8.5e-11 / 2.6e-10") == [(8.5e-11, pytest.approx(5e-13)),
                                             (2.6e-10, pytest.approx(5e-12))]
    assert printed("0.81″ / 2.6″") == [(0.81, pytest.approx(0.005)), (2.6, pytest.approx(0.05))]
    assert printed("203′ / 342′") == [(203.0, 0.5), (342.0, 0.5)]


@pytest.mark.slow
def test_readme_results_table_matches_a_run():
    rows = readme_rows()
    assert len(rows) == 6, sorted(rows)  # 2 cases x 3 methods
    jobs = [(c, s) for c in CASES.values() for s in SEEDS]
    results: dict[str, list[dict]] = {c: [] for c in CASES.values()}
    with ProcessPoolExecutor(2, mp_context=get_context("spawn")) as pool:
        for case_name, res in pool.map(one, jobs):
            results[case_name].append(res)
    failures = []
    for (case_name, method), cells in rows.items():
        for col, cell in zip(COLUMNS, cells, strict=True):
            errs = np.abs([r[method][col] for r in results[case_name]])
            measured = (np.median(errs), errs.max())
            for (value, half), got in zip(printed(cell), measured, strict=True):
                # 2 % over half a unit: a value printed from exactly half-way (8.55 -> 8.5)
                if abs(got - value) > 1.02 * half:
                    failures.append(f"{case_name} {method} {col}: README {value:g}, run {got:.3g}")
    assert not failures, "\n".join(failures)
