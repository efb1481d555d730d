"""Find or make a SocketCAN ``vcan0``, or run a command in a UML guest that has one.

On a host whose kernel has CAN support, :func:`available_vcan` returns a
usable ``vcan0`` (creating it when allowed).  Where the kernel has none
(``AF_CAN`` fails with errno 97), :func:`run_in_uml` runs a command inside a
User-Mode Linux guest booted from Debian testing's ``user-mode-linux``
package: the guest's root is the host's ``/`` (hostfs), so the command sees
the same files, virtualenv and working directory, and the guest has
``vcan0`` with ``mtu 72`` (CAN FD).

Examples
--------
>>> from testbed.socketcan_uml.runner import available_vcan, run_in_uml
>>> if available_vcan() is None:  # doctest: +SKIP
...     proc = run_in_uml([sys.executable, "-m", "pytest", "-m", "socketcan"], timeout=600)
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = [
    "UMLError",
    "available_vcan",
    "fetch",
    "in_uml_guest",
    "run_in_uml",
    "script_path",
]

_HERE = Path(__file__).resolve().parent
_ARPHRD_CAN = 280
_IFF_UP = 0x1
_CANFD_MTU = 72
_BOOT_GRACE = 90.0
_fetched: Path | None = None


class UMLError(RuntimeError):
    """The UML guest could not be prepared or booted, or it died.

    The message is one line that says why.  A command that ran and failed is
    not a `UMLError`: its exit code is in the returned ``CompletedProcess``.
    """


def script_path(name: str) -> Path:
    """Return the path of one of the package's shell scripts.

    Parameters
    ----------
    name : str
        ``"fetch.sh"``, ``"run.sh"`` or ``"uml-init.sh"``.

    Returns
    -------
    pathlib.Path
        The script, shipped beside this module as package data.
    """
    path = _HERE / name
    if not path.is_file():
        msg = f"{name} is missing beside {__file__}: was it shipped as package data?"
        raise UMLError(msg)
    return path


def in_uml_guest() -> bool:
    """Tell whether this process runs inside a guest started by ``run.sh``.

    Returns
    -------
    bool
        True when ``GRADNAV_UML_GUEST`` is ``"1"`` (set by the guest's init).
    """
    return os.environ.get("GRADNAV_UML_GUEST") == "1"


def _kernel_has_can() -> bool:
    """Tell whether the running kernel accepts ``AF_CAN`` raw sockets."""
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError:
        return False
    sock.close()
    return True


def _ip(*args: str) -> bool:
    """Run ``ip ARGS...`` quietly; tell whether it succeeded."""
    ip = shutil.which("ip") or "/usr/sbin/ip"
    try:
        res = subprocess.run([ip, *args], capture_output=True, check=False, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return res.returncode == 0


def _read_sys(channel: str, attr: str) -> str | None:
    """Read ``/sys/class/net/CHANNEL/ATTR`` or return None."""
    try:
        return (Path("/sys/class/net") / channel / attr).read_text().strip()
    except OSError:
        return None


def _usable(channel: str, fd: bool) -> bool:
    """Bring an existing CAN interface up (and to CAN FD mtu); test-bind it."""
    if _read_sys(channel, "type") != str(_ARPHRD_CAN):
        return False
    if fd and _read_sys(channel, "mtu") != str(_CANFD_MTU):
        _ip("link", "set", "down", channel)
        _ip("link", "set", channel, "mtu", str(_CANFD_MTU))
        if _read_sys(channel, "mtu") != str(_CANFD_MTU):
            return False
    flags = _read_sys(channel, "flags")
    if flags is None:
        return False
    if not int(flags, 16) & _IFF_UP:
        _ip("link", "set", "up", channel)
        flags = _read_sys(channel, "flags") or "0"
        if not int(flags, 16) & _IFF_UP:
            return False
    try:
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as sock:
            if fd:
                sock.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FD_FRAMES, 1)
            sock.bind((channel,))
    except OSError:
        return False
    return True


def available_vcan(channel: str = "vcan0", *, fd: bool = True) -> str | None:
    """Return a usable SocketCAN virtual interface of this kernel, if any.

    An existing ``channel`` is brought up (and to ``mtu 72`` when ``fd``);
    a missing one is created with ``modprobe vcan`` and ``ip link add dev
    CHANNEL type vcan`` when the kernel has CAN support and the process may
    (root or ``CAP_NET_ADMIN``).

    Parameters
    ----------
    channel : str, optional
        Interface name, ``"vcan0"`` by default.
    fd : bool, optional
        Require CAN FD frames (``mtu 72``); True by default.

    Returns
    -------
    str or None
        ``channel`` when it is up and a raw CAN socket binds to it, else
        None (for instance where ``AF_CAN`` fails with errno 97: then use
        :func:`run_in_uml`).
    """
    if not _kernel_has_can():
        return None
    if _read_sys(channel, "type") is None:
        modprobe = shutil.which("modprobe") or "/usr/sbin/modprobe"
        try:
            subprocess.run([modprobe, "vcan"], capture_output=True, check=False, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            pass
        if not _ip("link", "add", "dev", channel, "type", "vcan"):
            return None
        if fd:
            _ip("link", "set", channel, "mtu", str(_CANFD_MTU))
        _ip("link", "set", "up", channel)
    return channel if _usable(channel, fd) else None


def _last_line(text: str) -> str:
    """Return the last non-empty line of ``text`` (or a placeholder)."""
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "(no message)"


def fetch(timeout: float = 900.0) -> Path:
    """Prepare the UML kernel and its libc in the cache, once per process.

    Runs ``fetch.sh``, which is idempotent and fast once the cache
    (``$GRADNAV_UML_DIR``, default ``~/.cache/gradnav-uml``) is ready.

    Parameters
    ----------
    timeout : float, optional
        Seconds allowed for downloading and preparing (first run: ~10 s).

    Returns
    -------
    pathlib.Path
        The cache dir.

    Raises
    ------
    UMLError
        With fetch.sh's one-line reason, when it fails.
    """
    global _fetched
    if _fetched is not None and (_fetched / "READY").is_file():
        return _fetched
    try:
        res = subprocess.run(
            ["bash", str(script_path("fetch.sh"))],
            capture_output=True,
            text=True,
            check=False,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired as exc:
        msg = f"fetch.sh: timed out after {timeout:.0f}s"
        raise UMLError(msg) from exc
    if res.returncode != 0:
        raise UMLError(_last_line(res.stderr or res.stdout))
    _fetched = Path(_last_line(res.stdout))
    return _fetched


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    """Terminate ``proc``'s process group (run.sh, timeout, linux.uml)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            continue
        return


def run_in_uml(
    argv: Sequence[str],
    timeout: float,
    env: Mapping[str, str] | None = None,
    *,
    cwd: str | os.PathLike[str] | None = None,
    stream: bool = False,
    text: bool = True,
    keep_run_dir: bool = False,
) -> subprocess.CompletedProcess[str] | subprocess.CompletedProcess[bytes]:
    """Run a command inside a UML guest that has SocketCAN ``vcan0``.

    The guest's root file system is the host's, so ``argv`` is run as the
    host would run it (same paths, same virtualenv).  Boot takes 2-3 s.

    Parameters
    ----------
    argv : sequence of str
        The command, e.g. ``[sys.executable, "-m", "pytest", "tests/"]``.
    timeout : float
        Seconds for the whole run, boot included; enforced by ``run.sh``.
    env : mapping of str to str, optional
        Variables set for the command on top of this process's environment
        (which the command inherits, as with ``subprocess``).  ``GRADNAV_UML_*``
        variables here also configure the guest (see ``run.sh``).
    cwd : path-like, optional
        Working directory of the command; this process's by default.
    stream : bool, optional
        Let the command's output through to this process's stdout and stderr
        as it comes, instead of only capturing it.  Either way the returned
        ``stdout`` and ``stderr`` hold it.
    text : bool, optional
        Decode ``stdout`` and ``stderr`` as UTF-8 (True by default).
    keep_run_dir : bool, optional
        Keep the run dir (``argv0``, ``env0``, ``stdout``, ``stderr``, ``rc``,
        ``console.log``, ``timing``) even on success.

    Returns
    -------
    subprocess.CompletedProcess
        ``args`` is ``argv``, ``returncode`` the command's exit code.

    Raises
    ------
    UMLError
        When the guest cannot be prepared or booted, or dies: one line why.
    subprocess.TimeoutExpired
        When the run takes longer than ``timeout``.
    """
    if in_uml_guest():
        msg = "run_in_uml: already inside a UML guest; run the command directly"
        raise UMLError(msg)
    argv = [os.fspath(a) for a in argv]
    if not argv:
        msg = "run_in_uml: empty argv"
        raise ValueError(msg)
    fetch()
    run_dir = Path(tempfile.mkdtemp(prefix="gradnav-uml."))
    full_env = {**os.environ, **(env or {})}
    full_env["GRADNAV_UML_TIMEOUT"] = str(max(1, math.ceil(timeout)))
    full_env["GRADNAV_UML_RUN_DIR"] = str(run_dir)
    sink = None if stream else subprocess.PIPE
    ok = False
    try:
        proc = subprocess.Popen(
            ["bash", str(script_path("run.sh")), "--", *argv],
            env=full_env,
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=sink,
            stderr=sink,
            start_new_session=True,
        )
        try:
            _, run_err = proc.communicate(timeout=timeout + _BOOT_GRACE)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            raise subprocess.TimeoutExpired(argv, timeout) from None
        except BaseException:
            _kill_group(proc)
            raise
        rc_file = run_dir / "rc"
        if not rc_file.is_file():
            failure = run_dir / "failure"
            if failure.is_file():
                reason = _last_line(failure.read_text(errors="replace"))
            else:
                reason = _last_line((run_err or b"").decode(errors="replace"))
            if proc.returncode == 124:
                raise subprocess.TimeoutExpired(argv, timeout, stderr=reason)
            msg = f"run.sh: {reason}"
            raise UMLError(msg)
        out = (run_dir / "stdout").read_bytes() if (run_dir / "stdout").is_file() else b""
        err = (run_dir / "stderr").read_bytes() if (run_dir / "stderr").is_file() else b""
        returncode = int(rc_file.read_text().strip())
        ok = True
    finally:
        if ok and not keep_run_dir:
            shutil.rmtree(run_dir, ignore_errors=True)
    if text:
        return subprocess.CompletedProcess(
            argv, returncode, out.decode(errors="replace"), err.decode(errors="replace")
        )
    return subprocess.CompletedProcess(argv, returncode, out, err)
