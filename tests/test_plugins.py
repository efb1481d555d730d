"""Third-party estimation methods and error models, found through entry points alone.

Each test writes a tiny installed-looking package into tmp_path (a module and a
``*.dist-info`` directory whose ``entry_points.txt`` declares the entry), puts it on the
PYTHONPATH of a ``gradnav estimate`` subprocess, and checks the numbers that come out
against an independent expectation: the package is never imported by this process.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from synth import paper_record

from gradnav.attitude import azimuth_error_arcmin, vertical_error_arcsec
from gradnav.estimation.navigator import estimate

ANGLE_DEG = 7.0

METHOD_SOURCE = f'''
from scipy.spatial.transform import Rotation

from gradnav.estimation.methods import Method, MethodResult

TURN = Rotation.from_euler("z", {ANGLE_DEG}, degrees=True).as_matrix()


class Turned(Method):
    """The whole-record attitude turned by {ANGLE_DEG} deg about the local vertical."""

    name = "turned"
    title = "whole record, turned"
    rank = 100
    requires = ("whole_record",)

    def estimate(self, context):
        w = context.results["whole_record"]
        return MethodResult(self.name, w.match, w.coefficients, TURN @ w.mat_je, w.t_ref,
                            TURN @ w.mat_je_ref, w.branch)
'''

MODEL_SOURCE = '''
import numpy as np

from gradnav.model.errormodels import ErrorModel


class FirstArm(ErrorModel):
    """An error of arm 1 only: c = 1/rho_1 - 1/rho_1*."""

    name = "first_arm"
    n_params = 1
    scale = 1e-3

    def q_matrices(self, d):
        d = np.asarray(d, dtype=float)
        q = np.zeros((len(d), 1, 3, 3))
        q[:, 0, :, 0] = -d[:, :, 0]
        return q

    def truth(self, truth):
        return np.array([1.0 / truth["rho"][0] - 1.0 / self.arms[0]])

    def report(self, c):
        return {"rho1": 1.0 / (1.0 / self.arms[:1] + np.asarray(c, dtype=float))}

    def errors(self, c, truth):
        return {"rho1_m": self.report(c)["rho1"] - truth["rho"][0]}

    def effective_arms(self, c):
        return np.r_[self.report(c)["rho1"], self.arms[1:]]
'''


def plugin(root: Path, group: str, name: str, source: str, target: str) -> Path:
    """A package ``gn_plugin`` under ``root`` declaring ``name = gn_plugin.mod:target``."""
    pkg = root / "gn_plugin"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "mod.py").write_text(textwrap.dedent(source))
    info = root / "gn_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: gn-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{group}]\n{name} = gn_plugin.mod:{target}\n")
    return root


def gradnav(*args: str, pythonpath: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("gradnav")
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    return subprocess.run([str(exe), *args], capture_output=True, text=True, env=env,
                          timeout=600)


def run_dir(d: Path, rec, **estimate_entries) -> Path:
    d.mkdir()
    np.savez(d / "readings.npz", t=rec.t, specific_force=rec.specific_force)
    np.savez(d / "truth.npz", **rec.truth)
    nav = rec.config.to_dict()
    nav["estimate"].update(estimate_entries)
    import tomli_w

    (d / "nav.toml").write_text(tomli_w.dumps(nav))
    return d


PHASES = {"estimation_s": 10.0, "averaging_s": 3.0, "segments_s": (3.0, 10.0)}


def test_a_registered_method_is_computed_ranked_and_reported(tmp_path):
    rec = paper_record(14.0, seed=9, **PHASES)
    d = run_dir(tmp_path / "run", rec)
    root = plugin(tmp_path / "site", "gradnav.methods", "turned", METHOD_SOURCE, "Turned")
    out = d / "est.json"
    proc = gradnav("estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   "--truth", str(d), "--methods", "turned", "--json", str(out),
                   pythonpath=root)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(out.read_text())
    # only what was asked for is reported (whole_record ran as its requirement), and its
    # rank makes it the primary estimate
    assert list(res["methods"]) == ["turned"] and res["method"] == "turned"
    got = np.array(res["mat_je"])
    turn = Rotation.from_euler("z", ANGLE_DEG, degrees=True).as_matrix()
    # oracle 1: the same record's whole-record attitude, computed here, turned
    whole = estimate(rec.config, rec.t, rec.specific_force, methods=("whole_record",))
    np.testing.assert_allclose(got, turn @ whole.methods["whole_record"].mat_je, atol=1e-12)
    # oracle 2: the truth turned, within the whole-record accuracy (vertical 0.3", azimuth
    # 1.7' here; bounds ~3x), while the truth itself is 7 deg off in azimuth
    c_end = rec.truth["mat_je"][-1]
    assert vertical_error_arcsec(got, turn @ c_end) < 1.0
    assert abs(azimuth_error_arcmin(got, turn @ c_end)) < 5.0
    assert abs(abs(azimuth_error_arcmin(got, c_end)) - 60 * ANGLE_DEG) < 5.0
    assert res["errors"]["turned"]["azimuth_arcmin"] == pytest.approx(
        float(azimuth_error_arcmin(got, c_end)), abs=1e-9)
    # an unknown name: one line, exit 2, listing the registered ones, the plugin's too
    proc = gradnav("estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   "--methods", "turnd", pythonpath=root)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert "\n" not in err and "unknown estimation method 'turnd': registered are" in err
    assert {"paper", "smoothed", "turned", "whole_record"} <= set(
        err.split("registered are ")[1].split(", "))


def test_a_registered_error_model_estimates_its_coefficient(tmp_path):
    """A world whose only sensor error is arm 1's: a one-coefficient model finds it."""
    rec = paper_record(14.0, seed=9, arm_error=np.array([1e-3, 0.0, 0.0]), **PHASES)
    d = run_dir(tmp_path / "run", rec, error_model="first_arm")
    root = plugin(tmp_path / "site", "gradnav.error_models", "first_arm", MODEL_SOURCE,
                  "FirstArm")
    out = d / "est.json"
    proc = gradnav("estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   "--truth", str(d), "--methods", "whole_record,smoothed", "--json",
                   str(out), pythonpath=root)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(out.read_text())
    assert res["error_model"] == "first_arm"
    rho1_true = rec.truth["rho"][0]  # 1 m; the navigator was told 1.001 m
    # the told error is 1e-3 m; seeds 9, 1-3 of this record leave 7.3e-9 m at worst for
    # the whole-record fit and 8.6e-10 m smoothed (as the 3-arm model does): bounds ~3x
    for name, bound in (("whole_record", 2e-8), ("smoothed", 3e-9)):
        m = res["methods"][name]
        assert np.shape(m["rho1"]) == (1,)
        assert abs(m["rho1"][0] - rho1_true) < bound, name
        assert res["errors"][name]["rho1_m"][0] == pytest.approx(m["rho1"][0] - rho1_true,
                                                                 abs=1e-15)
        assert res["errors"][name]["vertical_arcsec"] < 1.0
    # without the plugin the name is unknown: one line naming the file and the field
    proc = gradnav("estimate", "--readings", str(d), "--nav", str(d / "nav.toml"),
                   pythonpath=tmp_path / "empty")
    assert proc.returncode == 2
    assert proc.stderr.strip().endswith(
        f"{d / 'nav.toml'}: [estimate] error_model: unknown error model 'first_arm': "
        "registered are arm_lengths, biases, calibration")
