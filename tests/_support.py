"""Test helpers shared by the test modules (imported as ``_support``).

The tests folder has no ``__init__.py`` on purpose: pytest then puts this folder, not
the repository root, on ``sys.path``, so the package under test is the installed one.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted((ROOT / "models").glob("*.xml"))


def phi(v: np.ndarray) -> np.ndarray:
    """Skew matrices of vectors (..., 3) -> (..., 3, 3), independent of the package."""
    v = np.asarray(v)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def run_cli(*args: str, check: bool = True, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run a console script of the installed package (``testbed`` or ``gradnav``)."""
    exe = Path(sys.executable).with_name(args[0])
    proc = subprocess.run(
        [str(exe), *args[1:]], capture_output=True, text=True, cwd=cwd, timeout=600
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"{args} failed ({proc.returncode}):\n{proc.stderr}")
    return proc




def one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """Assert a command failed as bad input: exit 2, one stderr line holding every needle."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


_SIG = re.compile(r"(Reading[XYZ]?): (\S+) m/s\^2")


def cantools_decode(log: Path, dbc, fd: bool, n: int) -> np.ndarray:
    """Readings (n, 4, 3) of a candump log as the ``cantools decode`` command reads it.

    An independent decoder: cantools' own CLI with our DBC, parsed from its text.
    """
    exe = Path(sys.executable).with_name("cantools")
    with open(log) as fh:
        proc = subprocess.run([str(exe), "decode", "--single-line", str(dbc)], stdin=fh,
                              capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    got = np.full((n, 4, 3), np.nan)
    k = -1
    for line in proc.stdout.splitlines():
        if " :: " not in line:
            continue
        name = line.split(" :: ")[1].split("(")[0]
        if name.startswith("SYNC"):
            k = int(re.search(r"SampleIndex: (\d+)", line)[1])
            continue
        nm = int(name[2])
        for sig, val in _SIG.findall(line):
            axis = "XYZ".index(sig[-1] if fd else name[-1])
            got[k, nm, axis] = float(val)
    return got
