"""``gradnav paper-table --runs DIR`` re-reads what ``benchmarks/paper_table.py --save`` kept.

Oracle: the benchmark's own ``--json``, computed from the runs in memory while it
simulated them; re-reading the saved ``readings.npz``/``truth.npz``/``nav.toml`` must give
the same errors, seed for seed. Two seeds, 20 s, two cases of the table.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from _support import ROOT

from gradnav.cli import main as gradnav

CASES = ("U=0", "rate 1e-8 uncompensated")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper_table")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "paper_table.py"), "--seeds", "2",
         "--jobs", "2", "--duration", "20", "--cases", ",".join(CASES), "--save",
         str(d / "runs"), "--json", str(d / "bench.json")],
        capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return d


def by_seed(results: dict) -> dict:
    """{case: [per-run errors]} in a seed-independent order (the pool is unordered)."""
    return {case: sorted(runs, key=lambda r: json.dumps(r, sort_keys=True))
            for case, runs in results.items() if runs}


def test_paper_table_rereads_saved_runs(saved, capsys):
    for case in CASES:
        assert sorted(p.name for p in (saved / "runs" / case).iterdir()) == ["seed-0", "seed-1"]
    out = saved / "table.json"
    assert gradnav(["paper-table", "--runs", str(saved / "runs"), "--json", str(out)]) == 0
    table = capsys.readouterr().out
    for case in CASES:
        assert case in table
    got = by_seed(json.loads(out.read_text()))
    want = by_seed(json.loads((saved / "bench.json").read_text()))
    assert set(got) == set(want) == set(CASES)
    for case in CASES:
        assert len(got[case]) == 2
        for g, w in zip(got[case], want[case], strict=True):
            assert set(g) == {"paper", "whole_record", "smoothed"}
            for method in g:
                assert "refused" not in g[method], g[method]
                for key, v in w[method].items():
                    np.testing.assert_allclose(g[method][key], v, rtol=1e-12, atol=0,
                                               err_msg=f"{case} {method} {key}")
    # and the figures are the paper's orders for U = 0 on this short record
    for r in got["U=0"]:
        assert r["whole_record"]["dw0"] < 5e-10 and r["whole_record"]["coef"] < 2e-8
        assert r["whole_record"]["vertical_arcsec"] < 1.5
    for r in got["rate 1e-8 uncompensated"]:  # the sensitivity row: arcminutes of vertical
        assert r["paper"]["vertical_arcsec"] > 30


def test_paper_table_refuses_an_empty_directory(tmp_path, capsys):
    assert gradnav(["paper-table", "--runs", str(tmp_path)]) == 2
    assert "no runs found" in capsys.readouterr().err
