"""The errors wrenchcal raises on purpose, and the exit status each one means.

The library raises these; the command line maps them to exit statuses in one
place (:class:`wrenchcal.cli.WrenchcalGroup`) and prints their message as one
line. Anything else that escapes a command is a bug and surfaces as one.

==========================  ======  =================================================
exception                   status  meaning
==========================  ======  =================================================
:class:`InputError`         2       a file, argument or path wrenchcal cannot use
:class:`CalibrationFailed`  3       the data cannot calibrate the robot (rank, fit)
:class:`VerdictError`       4       the run worked, but its verdict is "fail"
==========================  ======  =================================================

:class:`InputError` is also a :class:`ValueError` and :class:`CalibrationFailed`
a :class:`RuntimeError`, as they were before this module existed; both stay
importable from their old homes (``wrenchcal.io.InputError``,
``wrenchcal.calibrate.CalibrationFailed``).
"""

from __future__ import annotations

from collections.abc import Iterable

#: Exit status of a command that worked.
EXIT_OK = 0
#: Exit status of bad input (a file, argument or path).
EXIT_INPUT = 2
#: Exit status of data that cannot calibrate the robot.
EXIT_CALIBRATION_FAILED = 3
#: Exit status of a completed check whose verdict is "fail".
EXIT_VERDICT = 4
#: Exit status after Ctrl-C (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130
#: Exit status after SIGTERM (128 + 15: ``kill``, a job scheduler's time limit, ``systemctl stop``).
EXIT_TERMINATED = 143

#: Longest message the command line prints (characters); longer ones are cut with "…".
MAX_MESSAGE = 200


class WrenchcalError(Exception):
    """Base of the errors wrenchcal raises on purpose; ``exit_code`` is the CLI's exit status."""

    exit_code = 1
    #: What the command line prints before the message.
    label = "error"


class Terminated(BaseException):
    """SIGTERM arrived: raised in the main thread so that every cleanup (temporaries, workers) runs, as for Ctrl-C.

    A :class:`BaseException`, like :class:`KeyboardInterrupt`, so that no
    ``except Exception`` swallows it.
    """


class InputError(WrenchcalError, ValueError):
    """A file, argument or path that wrenchcal cannot use; the message is one line for the user."""

    exit_code = EXIT_INPUT


class CalibrationFailed(WrenchcalError, RuntimeError):
    """The data cannot calibrate the robot (rank deficiency, no convergence); the message says why."""

    exit_code = EXIT_CALIBRATION_FAILED
    label = "calibration failed"


class VerdictError(WrenchcalError):
    """A command ran to the end and its verdict is "fail" (``calibrate``: not_better or inconsistent).

    Its outputs are kept (``keeps_outputs``): they are complete, and they say
    what the verdict is.
    """

    exit_code = EXIT_VERDICT
    label = "verdict"
    keeps_outputs = True


def one_line(message: str, limit: int = MAX_MESSAGE) -> str:
    """The first line of ``message``, cut to ``limit`` characters (an ellipsis marks the cut)."""
    lines = str(message).strip().splitlines()
    first = lines[0].strip() if lines else ""
    return first if len(first) <= limit else first[: limit - 1].rstrip() + "…"


def format_items(items: Iterable[object], limit: int = 8) -> str:
    """``items`` joined by ", ", the first ``limit`` of them and "… (N in all)" when there are more."""
    values = [str(v) for v in items]
    if len(values) <= limit:
        return ", ".join(values)
    return ", ".join(values[:limit]) + f", … ({len(values)} in all)"
