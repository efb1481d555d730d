"""``gradnav estimate --log``: a CAN log written by ``testbed run`` through to the JSON.

The world streams a shortened §7 scenario on python-can's virtual bus and logs the
frames (BLF); the navigator decodes the log and estimates. Oracles: the world's
``truth.npz`` beside the run, and the same record read from ``readings.npz`` (the bus
words are the readings exactly, so both inputs must give the same estimate).
"""

import json

import numpy as np
import pytest
from _support import ROOT, run_cli

from gradnav.cli import main as gradnav

DURATION = 20.0
SAMPLES = int(DURATION / 0.01) + 1


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    d = tmp_path_factory.mktemp("logged")
    run_cli("testbed", "run", str(ROOT / "models" / "paper1993.xml"), "-i", "virtual", "-c",
            "gradnav-test-log", "--duration", str(DURATION), "--seed", "3", "--log",
            str(d / "run.blf"), "--out", str(d / "out"))
    return d


def estimate(d, *source):
    out = d / f"est-{source[0].lstrip('-')}.json"
    assert gradnav(["estimate", *source, "--nav", str(d / "out" / "nav.toml"),
                    "--truth", str(d / "out"), "--json", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.slow
def test_estimate_from_a_blf_log_against_the_truth(logged, capsys):
    d = estimate(logged, "--log", str(logged / "run.blf"))
    assert "azimuth" in capsys.readouterr().out
    h = d["health"]
    assert d["n_samples"] == h["samples"] == SAMPLES and h["gaps"] == [] == h["bridged"]["long"]
    assert h["receiver_gaps"] == h["lost_samples"] == 0 and h["received_samples"] == SAMPLES
    assert h["missing_samples"] == h["crc_failures"] == h["duplicates"] == 0
    assert h["sync"]["frames"] == SAMPLES
    with np.load(logged / "out" / "truth.npz") as z:
        truth = {k: z[k] for k in ("mat_je", "delta_omega0", "rho")}
    # the top-level fields are the whole-record method's, against truth.npz itself
    np.testing.assert_allclose(d["delta_omega0"], truth["delta_omega0"], rtol=0, atol=6e-10)
    np.testing.assert_allclose(d["rho"], truth["rho"], rtol=0, atol=2e-8)
    from gradnav.attitude import azimuth_error_arcmin, vertical_error_arcsec

    c_end = truth["mat_je"][SAMPLES - 1]
    assert vertical_error_arcsec(np.array(d["mat_je"]), c_end) < 1.5
    assert abs(azimuth_error_arcmin(np.array(d["mat_je"]), c_end)) < 20
    assert d["branch_rule"] == "up+fixed-point" and d["condition_number"] < 1e3
    # bounds ~3x the worst of seeds 1-5 on this 20 s record (whole record: 0.2-0.4",
    # 3-6'; paper, 3 s of averaging: 1.3-8.7", 3-135')
    w, p = d["errors"]["whole_record"], d["errors"]["paper"]
    assert w["vertical_arcsec"] < 1.5 and abs(w["azimuth_arcmin"]) < 20
    assert np.abs(w["delta_omega0"]).max() < 6e-10 and np.abs(w["rho_m"]).max() < 2e-8
    assert p["vertical_arcsec"] < 25 and abs(p["azimuth_arcmin"]) < 400
    assert np.abs(p["delta_omega0"]).max() < 2e-9 and np.abs(p["rho_m"]).max() < 5e-8


def test_log_and_readings_give_the_same_estimate(logged):
    from_log = estimate(logged, "--log", str(logged / "run.blf"))
    from_npz = estimate(logged, "--readings", str(logged / "out"))
    for key in ("delta_omega0", "rho", "mat_je", "azimuth_deg", "errors", "methods"):
        assert from_log[key] == from_npz[key], key
