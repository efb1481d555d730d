"""``gradnav estimate`` on every scenario in models/: it estimates within 3 sigma of the
truth, or refuses naming why."""

import json
from pathlib import Path

import numpy as np
import pytest

from gradnav.cliutil import build_parser, dispatch

ROOT = Path(__file__).resolve().parents[1]
CAUSES = ("ill-conditioned", "local minimum", "branch", "too short", "singular",
          "did not converge", "refused")


def cli(argv):
    return dispatch(build_parser("gradnav", "gradnav.commands", ("estimate",), "test"), argv)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted((ROOT / "models").glob("*.xml")), ids=lambda p: p.stem)
def test_estimate_estimates_or_names_the_cause(scenario, tmp_path, capsys):
    from testbed.world.simulation import simulate

    run = simulate(str(scenario), duration=20.0, seed=0)
    run.save(tmp_path)
    out = tmp_path / "est.json"
    rc = cli(["estimate", "--readings", str(tmp_path), "--nav", str(tmp_path / "nav.toml"),
              "--truth", str(tmp_path), "--json", str(out)])
    err = capsys.readouterr().err.strip()
    if rc:
        assert rc == 2 and "\n" not in err and any(c in err for c in CAUSES), err
        return
    d = json.loads(out.read_text())
    for name, m in d["methods"].items():  # every estimate reports its sigma, honestly
        s = m["sigma"]
        assert s["vertical_arcsec"] > 0 and s["azimuth_arcmin"] > 0
        assert np.all(np.asarray(s["delta_omega0"]) > 0)
        assert set(d["errors"][name]) >= {k for k in s if k in d["errors"][name]}
        err = d["errors"][name]
        assert err["vertical_arcsec"] <= 3 * s["vertical_arcsec"], (name, err, s)
        assert abs(err["azimuth_arcmin"]) <= 3 * s["azimuth_arcmin"], (name, err, s)
    for name, why in d["refused"].items():  # a method that refused names why
        assert any(c in why for c in CAUSES), (name, why)
