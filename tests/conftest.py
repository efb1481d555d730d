"""Shared fixtures: ideal simulation runs of every scenario (computed once)."""

from pathlib import Path

import pytest
from _support import MODELS, run_cli


@pytest.fixture(scope="session")
def ideal_runs(tmp_path_factory) -> dict[str, Path]:
    """``testbed simulate --ideal`` output of every scenario, over its whole duration."""
    out = {}
    for model in MODELS:
        d = tmp_path_factory.mktemp(model.stem)
        run_cli("testbed", "simulate", str(model), "--seed", "7", "--ideal", "--quiet",
                "--out", str(d))
        out[model.stem] = d
    return out
