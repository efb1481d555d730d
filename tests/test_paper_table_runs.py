"""``gradnav paper-table --runs DIR`` re-reads what ``benchmarks/paper_table.py --save`` kept.

Oracle: the campaign's stored rows, computed on the Dask workers from the runs in memory
while they simulated them; re-reading the saved ``readings.npz``/``truth.npz``/``nav.toml``
must give the same errors, seed for seed. Two seeds, 20 s, two cases of the table.
"""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from _support import ROOT

from gradnav.cli import main as gradnav

sys.path.insert(0, str(ROOT / "benchmarks"))
from paper_table import store_name  # noqa: E402

CASES = ("U=0", "rate 1e-8 uncompensated")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper_table")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "paper_table.py"), "--seeds", "2",
         "--workers", "2", "--duration", "20", "--cases", ",".join(CASES), "--save",
         str(d / "runs"), "--out", str(d / "store"), "--json", str(d / "bench.json")],
        capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return d


KEYS = {"dw0": "delta_omega0", "coef": "coefficients", "vertical_arcsec": "vertical_arcsec",
        "azimuth_arcmin": "azimuth_arcmin"}


@pytest.mark.slow
def test_paper_table_rereads_saved_runs(saved, capsys):
    for case in CASES:
        assert sorted(p.name for p in (saved / "runs" / case).iterdir()) == ["seed-0", "seed-1"]
    out = saved / "table.json"
    assert gradnav(["paper-table", "--runs", str(saved / "runs"), "--json", str(out)]) == 0
    table = capsys.readouterr().out
    for case in CASES:
        assert case in table
    # per case, the runs in seed order (seed-0, seed-1); cases without runs are empty
    got = {c: runs for c, runs in json.loads(out.read_text()).items() if runs}
    assert set(got) == set(CASES)
    for case in CASES:
        rows = pd.read_parquet(saved / "store" / store_name(case) / "runs").sort_values("seed")
        assert list(rows["seed"]) == [0, 1] and set(rows["status"]) == {"ok"}
        assert len(got[case]) == 2
        for g, (_, w) in zip(got[case], rows.iterrows(), strict=True):
            assert set(g) == {"paper", "whole_record", "smoothed"}
            for method in g:
                assert "refused" not in g[method], g[method]
                for key, col in KEYS.items():
                    np.testing.assert_allclose(g[method][key], w[f"{method}.{col}"],
                                               rtol=1e-12, atol=0,
                                               err_msg=f"{case} {method} {key}")
    # the benchmark's summary has median, 95th percentile and worst of the same rows
    summary = json.loads((saved / "bench.json").read_text())
    v = [r["smoothed"]["vertical_arcsec"] for r in got["U=0"]]
    s = summary["U=0"]["smoothed"]["vertical_arcsec"]
    assert s["median"] == pytest.approx(np.median(v)) and s["worst"] == pytest.approx(max(v))
    # and the figures are the paper's orders for U = 0 on this short record
    for r in got["U=0"]:
        assert r["whole_record"]["dw0"] < 5e-10 and r["whole_record"]["coef"] < 2e-8
        assert r["whole_record"]["vertical_arcsec"] < 1.5
    for r in got["rate 1e-8 uncompensated"]:  # the sensitivity row: arcminutes of vertical
        assert r["paper"]["vertical_arcsec"] > 30


def test_paper_table_refuses_an_empty_directory(tmp_path, capsys):
    assert gradnav(["paper-table", "--runs", str(tmp_path)]) == 2
    assert "no runs found" in capsys.readouterr().err
