"""``gradnav listen`` on log files: samples saved, and bad logs as one clear line."""

import json

import numpy as np
from _support import ROOT, run_cli

PAPER = ROOT / "models" / "paper1993.xml"


def test_listen_saves_what_the_streamer_sent(tmp_path):
    log = tmp_path / "traffic.blf"
    run_cli("testbed", "run", str(PAPER), "-i", "virtual", "-c", "cli-test", "--duration", "1",
            "--seed", "2", "--log", str(log), "--out", str(tmp_path / "run"))
    run_cli("gradnav", "listen", "--log", str(log), "--quiet", "--samples",
            str(tmp_path / "rx.npz"), "--json", str(tmp_path / "rx.json"))
    rx = np.load(tmp_path / "rx.npz")
    sent = np.load(tmp_path / "run" / "readings.npz")
    np.testing.assert_array_equal(rx["index"], np.arange(101))
    np.testing.assert_array_equal(rx["t"], sent["t"])
    assert np.array_equal(rx["specific_force"].view(np.int64),
                          sent["specific_force"].view(np.int64))
    stats = json.loads((tmp_path / "rx.json").read_text())["stats"]
    assert stats["received"] == stats["used"] == 13 * 101


def test_unreadable_log_is_one_line_naming_the_file(tmp_path):
    bad = tmp_path / "broken.log"
    bad.write_text("(0.000100) vcan0 080#0011223344556677\nnot a candump line\n")
    proc = run_cli("gradnav", "listen", "--log", str(bad), "--quiet", check=False)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert "\n" not in err and "Traceback" not in err
    assert f"{bad}:2: timestamp 'not' is not '(seconds)'" in err
