"""Motion laws: the registry, a third-party law installed as a package, unknown names."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from _support import ROOT, phi
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from testbed.world.motions import MOTIONS, MotionLaw

PAPER = ROOT / "models" / "paper1993.xml"
MOTION_LINE = '<text name="gradnav/motion" data="sine"/>'
BUILT_IN = ["dynamics", "earth_fixed", "positions", "sine"]
RATE = (0.01, -0.02, 0.03)  # s^-1, body axes


def test_built_in_laws_are_registered_through_entry_points():
    assert set(BUILT_IN) <= set(MOTIONS.names())
    for name in BUILT_IN:
        assert issubclass(MOTIONS.get(name), MotionLaw)


def _law_package(root: Path) -> Path:
    """A package `spinlaw` as pip would install it: a module and its dist-info."""
    root.mkdir()
    (root / "spinlaw.py").write_text(textwrap.dedent('''
        import numpy as np

        from testbed.world import truth
        from testbed.world.motions import Prescribed


        class ConstantRate(Prescribed):
            """omega = the scenario's spin_rate, constant, body axes."""

            PARAMS = {"spin_rate": ("num", 3, None)}

            def rate(self, mat_je0, earth_rate):
                return truth.ConstantMotion(np.asarray(self.params["spin_rate"]))
    '''))
    info = root / "spinlaw-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: spinlaw\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[testbed.motions]\nconstant_rate = spinlaw:ConstantRate\n")
    return root


def _scenario(tmp_path: Path, motion: str, extra: str = "") -> Path:
    text = PAPER.read_text()
    assert MOTION_LINE in text
    path = tmp_path / f"{motion}.xml"
    path.write_text(text.replace(
        MOTION_LINE, f'<text name="gradnav/motion" data="{motion}"/>{extra}'))
    return path


def _simulate(scenario: Path, out: Path, pythonpath: Path | None = None):
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    exe = Path(sys.executable).with_name("testbed")
    return subprocess.run(
        [str(exe), "simulate", str(scenario), "--out", str(out), "--duration", "3",
         "--ideal", "--quiet"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)


def test_a_law_from_another_package_drives_the_run(tmp_path):
    pkg = _law_package(tmp_path / "site")
    extra = f'<numeric name="gradnav/spin_rate" data="{" ".join(map(str, RATE))}"/>'
    sc = _scenario(tmp_path, "constant_rate", extra)
    out = tmp_path / "run"
    proc = _simulate(sc, out, pkg)
    assert proc.returncode == 0, proc.stderr

    tr = np.load(out / "truth.npz")
    r = np.load(out / "readings.npz")
    t, w = tr["t"], tr["omega"]
    assert len(t) == 301
    np.testing.assert_array_equal(w, np.broadcast_to(RATE, w.shape))
    np.testing.assert_array_equal(tr["omega_dot"], 0.0)

    # Independent attitude oracle: a constant body rate turns mat_ie by exp(Phi(w) t),
    # and I turns from J at the Earth rate about the ENU axis (0, cos phi, sin phi).
    lat = np.radians(tr["latitude_deg"])
    u_j = tr["earth_rate"] * np.array([0.0, np.cos(lat), np.sin(lat)])
    m_ij = Rotation.from_rotvec(np.outer(t, u_j)).as_matrix()
    m_ie = m_ij @ tr["mat_je"]
    want = m_ie[0] @ np.stack([expm(phi(np.array(RATE)) * tk) for tk in t])
    assert np.abs(m_ie - want).max() < 1e-12

    # The readings come from MuJoCo's state the law set (mj_inverse): (3.1) with
    # omega_dot = 0, N = Phi(w)^2 - C' T_J C.
    f = r["specific_force"]
    n = np.stack([(f[:, i] - f[:, 0]) / tr["rho"][i - 1] for i in (1, 2, 3)], -1)
    c = tr["mat_je"]
    expected = phi(w) @ phi(w) - np.einsum("nji,jk,nkl->nil", c, tr["T_J"], c)
    assert np.abs(n - expected).max() <= 1e-12


def test_a_law_s_own_parameter_is_required_and_validated(tmp_path):
    pkg = _law_package(tmp_path / "site")
    missing = _scenario(tmp_path, "constant_rate")
    proc = _simulate(missing, tmp_path / "o1", pkg)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and str(missing) in line
    assert '<numeric name="gradnav/spin_rate">: required but missing' in line

    short = _scenario(tmp_path, "constant_rate", '<numeric name="gradnav/spin_rate" data="1 2"/>')
    proc = _simulate(short, tmp_path / "o2", pkg)
    assert proc.returncode == 2
    assert "gradnav/spin_rate" in proc.stderr and "expected 3 values, got 2" in proc.stderr


@pytest.mark.parametrize("with_package", [False, True], ids=["built-in", "with-spinlaw"])
def test_unknown_motion_is_one_line_listing_the_registered_laws(tmp_path, with_package):
    pkg = _law_package(tmp_path / "site") if with_package else None
    sc = _scenario(tmp_path, "spin")
    proc = _simulate(sc, tmp_path / "o", pkg)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    names = sorted([*BUILT_IN, *(["constant_rate"] if with_package else [])])
    assert line.endswith(
        f'{sc}: <text name="gradnav/motion">: unknown motion law \'spin\': '
        f"registered are {', '.join(names)}")


def test_a_parameter_no_law_declares_is_unknown(tmp_path):
    # The paper's file carries sine's parameters; under another law they are some
    # registered law's and ignored, but a name no law declares is an error.
    sc = _scenario(tmp_path, "earth_fixed", '<numeric name="gradnav/spin_rate" data="1 2 3"/>')
    proc = _simulate(sc, tmp_path / "o", None)
    assert proc.returncode == 2
    assert f"{sc}: <custom> gradnav/spin_rate: unknown parameter" in proc.stderr
