"""The exceptions of ``gradnav`` and ``testbed``: one root, two branches.

:class:`GradnavError` is the root of every exception the two packages raise on purpose.
Under it, :class:`InputError` is *bad input*: something the user can fix (a file, a field,
an option, a record too short or too poor for a method). The command lines print it as one
line naming the file, field and reason, and exit with status 2 (so does an
installation the user must repair, such as an unbuilt plugin). Anything else, a
:class:`GradnavError` that is not an :class:`InputError` or any other exception, is a bug:
it keeps its traceback and exits with status 1.

=====================================  ===============================================
exception                              raised for
=====================================  ===============================================
:class:`InputError`                    bad input in general (a ``ValueError`` too)
:class:`ConfigError`                   a bad ``nav.toml``
:class:`ScenarioError`                 a bad scenario (MJCF) file
:class:`RecordError`                   a bad run directory (readings, truth, meta)
:class:`OutputError`                   an output that cannot be written (no permission,
                                       a full disk, a file-size limit)
:class:`LogError`                      an unreadable CAN log
:class:`BusError`                      a CAN bus that cannot be opened
:class:`UnknownNameError`              a name no registry knows (lists the known ones)
:class:`EstimationRefused`             a method that cannot estimate from this record
:class:`IllConditionedError`           ... because its system is ill-conditioned
:class:`ConvergenceError`              ... because it stopped in a wrong minimum
:class:`BranchError`                   ... because the attitude branch is undecided
:class:`FrameError`                    a CAN frame rejected by the codec (a data fault:
                                       the receiver counts it, nothing prints it)
:class:`PluginError`                   the MuJoCo plugin cannot be built or loaded
:class:`Interrupted`                   Ctrl-C or SIGTERM (a ``KeyboardInterrupt``,
                                       exit status 130 or 143; :mod:`gradnav.interrupts`)
=====================================  ===============================================
"""

from __future__ import annotations

import signal


class GradnavError(Exception):
    """Root of every exception raised on purpose by ``gradnav`` and ``testbed``."""


class InputError(GradnavError, ValueError):
    """Bad input the user can fix: printed as one line, exit status 2, no traceback."""


class ConfigError(InputError):
    """A bad navigator configuration; the message names the file and the field."""


class ScenarioError(InputError):
    """A scenario file is malformed; the message names the file and the element."""


class RecordError(InputError):
    """A run directory (readings, truth, nav.toml, run.json) is missing or malformed."""


class OutputError(InputError):
    """An output the command cannot write (no permission, no space, a file-size limit).

    The machine's to fix, not a bug: one line naming the file and the reason, exit 2.
    """


class LogError(InputError):
    """A CAN log file that cannot be read; the message names the file and the line."""


class BusError(InputError):
    """A CAN bus that cannot be opened (no such interface or channel)."""


class UnknownNameError(InputError):
    """A name that a registry does not know; the message lists the registered ones."""


class EstimationRefused(InputError):
    """A method refuses to estimate from this record (too short, too poor, undecided)."""


class IllConditionedError(EstimationRefused):
    """The matching system is too ill-conditioned to solve."""


class ConvergenceError(IllConditionedError):
    """The fit stopped in a wrong (local) minimum, or did not converge."""


class BranchError(EstimationRefused):
    """The attitude branch (eigenvector signs) cannot be decided from the data."""


class FrameError(GradnavError, ValueError):
    """A CAN frame that cannot be used; ``reason`` says why.

    Parameters
    ----------
    reason : gradnav.bus.frames.Reason
        Machine-readable cause.
    detail : str
        One line for humans.
    layout : gradnav.bus.frames.Layout or None
        The DBC message the frame ID named, if any.
    """

    def __init__(self, reason, detail: str, layout=None) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason, self.layout = reason, layout


class PluginError(InputError):
    """The gradfield MuJoCo plugin is not built or was built for another MuJoCo.

    The user's to fix (the message says how: reinstall), so it is one line, exit 2.
    """


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) or SIGTERM: the run stops, keeps what ran, says it is partial.

    A ``KeyboardInterrupt``, so that code written for Ctrl-C handles SIGTERM alike.

    Parameters
    ----------
    signum : int
        ``signal.SIGINT`` or ``signal.SIGTERM``.
    detail : str
        What was kept (one line), added by whoever kept it.
    """

    def __init__(self, signum: int = signal.SIGINT, detail: str = "") -> None:
        super().__init__(detail)
        self.signum, self.detail = int(signum), detail

    @property
    def exit_status(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM (as a shell reports)."""
        return 128 + self.signum

    @property
    def what(self) -> str:
        """``interrupted`` (SIGINT) or ``terminated`` (SIGTERM)."""
        return "terminated" if self.signum == signal.SIGTERM else "interrupted"

    def with_detail(self, detail: str) -> Interrupted:
        """The same interruption, saying what was kept."""
        return Interrupted(self.signum, detail)
