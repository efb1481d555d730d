"""Shared fixtures: ideal simulation runs of every scenario (computed once)."""

import os
from pathlib import Path

import can
import pytest
from _support import MODELS, run_cli

from testbed.socketcan_uml import available_vcan


@pytest.fixture(scope="session")
def vcan() -> str:
    """A real SocketCAN ``vcan0``: the host's, or the UML guest's.

    Without one the test is skipped here and runs in the guest through
    tests/test_socketcan.py; inside the guest (GRADNAV_REQUIRE_VCAN=1) a missing
    vcan0 is a failure, never a skip.
    """
    name = available_vcan()
    if name is None:
        if os.environ.get("GRADNAV_REQUIRE_VCAN") == "1":
            pytest.fail("GRADNAV_REQUIRE_VCAN=1 but no usable vcan0")
        pytest.skip("no SocketCAN vcan0 on this kernel: test_socketcan.py runs it in UML")
    return name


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


@pytest.fixture(autouse=True)
def no_bus_left_open(monkeypatch):
    """Fail any test that leaves a python-can bus of this process open (python-can's
    own suite does the same): an open bus leaks a socket or a virtual channel."""
    opened: list[can.BusABC] = []  # strong references: a dropped bus is still a leak
    init = can.BusABC.__init__

    def tracking_init(self, *args, **kwargs):
        opened.append(self)
        init(self, *args, **kwargs)

    monkeypatch.setattr(can.BusABC, "__init__", tracking_init)
    yield
    left = [f"{type(b).__name__}({b.channel_info})" for b in opened
            if not getattr(b, "_is_shutdown", True)]
    for b in opened:
        if not getattr(b, "_is_shutdown", True):
            b.shutdown()
    assert not left, f"test left CAN buses open: {', '.join(left)}"
