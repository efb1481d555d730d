"""Bad input to any command is one clear line on stderr and exit status 2."""

import pytest
from _support import ROOT, run_cli

PAPER = str(ROOT / "models" / "paper1993.xml")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("testbed", "simulate", PAPER, "--duration", "nan", "--out", "o"), "--duration"),
        (("testbed", "simulate", PAPER, "--duration", "inf", "--out", "o"), "--duration"),
        (("testbed", "simulate", PAPER, "--seed", "-1", "--out", "o"), "--seed"),
        (("testbed", "simulate", PAPER, "--duration", "1e12", "--out", "o"), "samples"),
        (("testbed", "simulate", "nope.xml", "--out", "o"), "nope.xml"),
        (("testbed", "run", PAPER, "-i", "virtual", "-c", "x", "--duration", "-3"), "--duration"),
        (("testbed", "hil", PAPER, "--duration", "0.5", "--quiet"), "testbed hil: error"),
        (("testbed", "hil", PAPER, "-i", "socketcan", "--quiet"), "-c CHANNEL"),
        (("testbed", "field", "--latitude", "91", "--height", "0"), "--latitude"),
        (("gradnav", "estimate", "--nav", "missing.toml", "--readings", "."), "missing.toml"),
        (("gradnav", "estimate", "--nav", "x.toml"), "exactly one of"),
        (("gradnav", "listen", "--log", "missing.log"), "missing.log"),
        (("gradnav", "listen", "--idle", "0", "--log", "x.log"), "--idle"),
    ],
)
def test_bad_input_is_one_line(tmp_path, args, needle):
    proc = run_cli(*args, check=False, cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    err = proc.stderr.strip()
    assert "Traceback" not in err
    assert needle in err, err
    # argparse prints its usage before the error line; everything else is one line
    assert len([ln for ln in err.splitlines() if not ln.startswith(("usage:", " "))]) == 1, err


@pytest.mark.slow
def test_wrong_truth_is_refused_before_estimating(tmp_path):
    short, long_ = tmp_path / "short", tmp_path / "long"
    run_cli("testbed", "simulate", PAPER, "--duration", "2", "--out", str(short), "--quiet")
    run_cli("testbed", "simulate", PAPER, "--duration", "4", "--out", str(long_), "--quiet")
    proc = run_cli("gradnav", "estimate", "--readings", str(long_), "--nav",
                   str(long_ / "nav.toml"), "--truth", str(short), check=False)
    assert proc.returncode == 2 and "not this record's truth" in proc.stderr
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "truth.npz").write_text("not an archive")
    proc = run_cli("gradnav", "estimate", "--readings", str(long_), "--nav",
                   str(long_ / "nav.toml"), "--truth", str(tmp_path / "junk"), check=False)
    assert proc.returncode == 2 and "truth.npz" in proc.stderr and "Traceback" not in proc.stderr
