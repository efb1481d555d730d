import json
import re

import numpy as np
import pytest
import tomli_w
from synth import paper_record

from gradnav.cliutil import build_parser, dispatch


def cli(argv):
    return dispatch(build_parser("gradnav", "gradnav.commands", ("estimate", "paper_table"),
                                 "test"), argv)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    rec = paper_record(14.0, seed=9)
    np.savez(d / "readings.npz", t=rec.t, specific_force=rec.specific_force)
    np.savez(d / "truth.npz", **rec.truth)
    c = rec.config
    nav = {"position": {"latitude_deg": c.latitude_deg, "height_m": c.height_m},
           "field": {"model": "paper"},
           "sensors": {"arms_m": c.arms_m.tolist(), "sample_step_s": c.sample_step_s},
           "prior": {"t0_s": 0.0, "omega0": c.omega0.tolist()},
           "estimate": {"error_model": "arm_lengths", "estimation_s": 10.0, "averaging_s": 3.0,
                        "segments_s": [3.0, 10.0]}}
    (d / "nav.toml").write_text(tomli_w.dumps(nav))
    return d


def test_estimate_writes_the_json_contract(run_dir, capsys):
    out = run_dir / "est.json"
    assert cli(["estimate", "--readings", str(run_dir), "--nav", str(run_dir / "nav.toml"),
                "--truth", str(run_dir), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert np.shape(d["delta_omega0"]) == (3,) and np.shape(d["rho"]) == (3,)
    assert np.shape(d["mat_je"]) == (3, 3)
    for key in ("roll_deg", "pitch_deg", "azimuth_deg", "branch_rule", "condition_number",
                "health"):
        assert key in d
    for method in ("paper", "whole_record"):
        e = d["errors"][method]
        assert set(e) >= {"delta_omega0", "rho_m", "vertical_arcsec", "azimuth_arcmin"}
    assert abs(d["errors"]["whole_record"]["vertical_arcsec"]) < 2
    assert "azimuth" in capsys.readouterr().out


def test_estimate_errors_are_one_line(run_dir, capsys):
    assert cli(["estimate", "--nav", str(run_dir / "nav.toml")]) == 2
    assert "exactly one of" in capsys.readouterr().err
    bad = run_dir / "bad.toml"
    text = (run_dir / "nav.toml").read_text()
    bad.write_text(re.sub(r"(?m)^sample_step_s = .*$", "", text))
    assert cli(["estimate", "--readings", str(run_dir), "--nav", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "[sensors] sample_step_s: missing" in err and "\n" not in err
    bad.write_text(text.replace("sample_step_s", "step"))
    assert cli(["estimate", "--readings", str(run_dir), "--nav", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(f"{bad}: [sensors] step: unknown key") and "\n" not in err
    assert cli(["estimate", "--readings", str(run_dir), "--nav", str(run_dir / "nav.toml"),
                "--methods", "whole_record,kalman"]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown estimation method 'kalman': registered are" in err and "\n" not in err
    assert "whole_record" in err
