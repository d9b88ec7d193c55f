"""Two time-series CSV logs (joints, wrench) turned into a recording.

A robot controller and an F/T sensor driver often log separately: each writes a
CSV with its own time column, at its own instants and rate (joints at 100 Hz,
wrench at 500 Hz, say), on one common time base. :func:`logs_to_recording`
reads both, checks that the two clocks overlap, and cuts them into still
windows exactly as a ROS bag is cut (:func:`wrenchcal.recording.still_windows`,
:func:`wrenchcal.recording.recording_from_still_windows`): joint speed measured
over ``speed_span_s`` (0.1 s), so encoder quantisation does not read as motion.

Files (``docs/recording.md``, "From two time-series logs"):

* time column ``t`` or ``t_s``, seconds, any origin; the joint log's times
  strictly increase, the wrench log's never decrease;
* joint log: the robot's file columns (``robot.joints.columns``, e.g.
  ``q1_mm, q2_deg``), or, with ``joint_columns``, the named columns in SI
  (rad, m for prismatic joints) in robot joint order, other columns ignored
  (a name in mm or deg, ``q2_deg``, is refused, not converted);
* wrench log: ``Fx_N, Fy_N, Fz_N, Tx_Nm, Ty_Nm, Tz_Nm``;
* ``#`` comment lines before the header; every cell a finite number.
"""

from __future__ import annotations

import os
import re
from typing import Sequence

import numpy as np

from wrenchcal.io import InputError, column_names, format_number, read_table
from wrenchcal.recording import (
    Recording,
    StillnessSettings,
    _check_units,
    _layout,
    _one_line,
    recording_from_still_windows,
)
from wrenchcal.robots.base import WRENCH_COLUMNS, Array, Robot

#: Accepted names of the time column, s.
TIME_COLUMNS: tuple[str, ...] = ("t", "t_s")
#: The SI unit of each joint kind, in words.
_SI_WORDS = {"length": "metres", "angle": "radians"}
#: Words of a column name (after its first, in any case) that say a unit other than rad or m.
_NON_SI_SUFFIXES = {
    **{word: "degrees" for word in ("deg", "degs", "degree", "degrees")},
    "mm": "millimetres", "cm": "centimetres", "mrad": "milliradians", "urad": "microradians", "um": "micrometres",
}


def _read_log(name: str, wanted: Sequence[str], *, others_allowed: bool, what: str) -> tuple[Array, Array, list[int], list[str]]:
    """Times, the ``wanted`` columns ``(N, len(wanted))``, data line numbers and comments of one log.

    Raises
    ------
    InputError
        As :func:`logs_to_recording`.
    """
    header, lines = _layout(name)
    if header:
        header[0] = header[0].lstrip("\ufeff")  # a spreadsheet's byte-order mark is not part of the name
    expected = f"t (or t_s), {', '.join(wanted)}"
    if not header:
        raise InputError(f"{name}: empty file (expected a header with columns {expected})")
    times = [column for column in header if column in TIME_COLUMNS]
    if not times:
        other_unit = [column for column in header if column.partition("_")[0] == "t"]
        if other_unit:
            raise InputError(f"{name}: column {other_unit[0]}: wrenchcal expects t or t_s (seconds)")
        raise InputError(f"{name}: no time column t or t_s (seconds) in the {what} (columns there: {', '.join(header)})")
    if len(set(times)) > 1:
        raise InputError(f"{name}: both t and t_s: the {what} needs one time column")
    time = times[0]
    others = [column for column in header if column != time and column not in wanted]
    if not others_allowed:
        _check_units(name, header, wanted)
        if others:
            raise InputError(f"{name}: unknown column(s): {', '.join(column_names(others))} (expected {expected})")
    missing = [column for column in wanted if column not in header]
    if missing:
        raise InputError(f"{name}: missing column(s): {', '.join(missing)} (columns there: {', '.join(header)})")
    numbers, _, comments = read_table(name, [time, *wanted], optional=sorted(set(others)), text_columns=sorted(set(others)))
    t = numbers[time]
    return t, np.column_stack([numbers[column] for column in wanted]), lines, comments


def _check_order(name: str, t: Array, lines: list[int], strict: bool, what: str) -> None:
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0.0 if strict else step < 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        rule = "strictly increase" if strict else "never decrease"
        raise InputError(
            f"{name}: line {lines[k]}: t = {format_number(t[k])} s after {format_number(t[k - 1])} s; {what} times must {rule}"
        )


def _check_si_suffixes(name: str, joint_columns: Sequence[str], robot: Robot) -> None:
    """Refuse a joint column named in a unit other than rad or m (``q2_deg``, ``q1_MM``, ``q5_deg_filt``): joint columns are SI.

    As for any column in a unit wrenchcal does not expect there
    (:func:`wrenchcal.recording._check_units`), the column is refused, not
    converted.

    Raises
    ------
    InputError
        Naming the first such column and the unit expected for its joint.
    """
    for column, joint, kind in zip(joint_columns, robot.joints.names, robot.joints.kinds):
        words = [part.lower() for part in re.split(r"[_.\s]+", column)[1:]]  # after the name: q2_DEG, q5_deg_filt, q6.deg
        unit = next((_NON_SI_SUFFIXES[word] for word in words if word in _NON_SI_SUFFIXES), None)
        if unit is not None:
            raise InputError(
                f"{name}: column {column}: joint columns are read in {_SI_WORDS[kind]} (joint {joint}), not {unit}; "
                f"convert it, or give no joint columns for a log in the robot's columns {', '.join(robot.joints.columns)}"
            )


def logs_to_recording(
    joints_path: str | os.PathLike[str],
    wrench_path: str | os.PathLike[str],
    robot: Robot,
    *,
    joint_columns: Sequence[str] | None = None,
    settings: StillnessSettings = StillnessSettings(),
) -> Recording:
    """Turn a joint log and a wrench log into a recording: one configuration per still window.

    Parameters
    ----------
    joints_path : path
        CSV with ``t`` (or ``t_s``) in s and the joints: the robot's file
        columns (mm, deg), or the ``joint_columns`` in SI.
    wrench_path : path
        CSV with ``t`` (or ``t_s``) in s on the same time base and
        ``Fx_N … Tz_Nm`` (sensor frame).
    robot : Robot
    joint_columns : sequence of str, optional
        Names of the joint columns in robot joint order, values in rad (m for
        prismatic joints); the log's other columns are ignored. A name with a
        file-unit suffix (``q2_deg``, ``q1_mm``) is refused.
    settings : StillnessSettings
        How still windows are found (:func:`wrenchcal.recording.still_windows`).

    Returns
    -------
    Recording
        Configurations ``"w000"``, ... in time order (module docstring); ``t``
        the wrench log's own times.

    Raises
    ------
    InputError
        Missing, unreadable or empty file; no time column, both ``t`` and
        ``t_s``, a time column in another unit; unknown (joint log without
        ``joint_columns``, wrench log), missing or wrong-unit columns; a cell
        that is not a finite number; joint times that do not strictly
        increase, wrench times that decrease; clocks that do not overlap; no
        still window, or none with ``min_samples`` wrench samples.
        Also if ``joint_columns`` does not name each joint once, or names one
        in mm or deg.
    ValueError
        If ``settings`` has no speed limit for one of the robot's joint kinds.
    """
    joints_name, wrench_name = os.fspath(joints_path), os.fspath(wrench_path)
    n_joints = len(robot.joints)
    if joint_columns is not None:
        joint_columns = tuple(joint_columns)
        if len(joint_columns) != n_joints or len(set(joint_columns)) != n_joints or not all(isinstance(c, str) and c for c in joint_columns):
            raise InputError(
                f"joint columns must name the {n_joints} joints of robot {robot.name!r} ({', '.join(robot.joints.names)}) once each, "
                f"in robot order; got {', '.join(map(str, joint_columns)) or 'none'}"
            )
        if any(column in TIME_COLUMNS for column in joint_columns):
            raise InputError(f"joint columns cannot be the time column: {', '.join(joint_columns)}")
        names = tuple(robot.joints.message_names)
        if set(joint_columns) == set(names) and joint_columns != names:  # the robot's own names, shuffled: read positionally, silently wrong
            raise InputError(
                f"joint columns name the joints of robot {robot.name!r} in another order: give them in robot order, {', '.join(names)}"
            )
        _check_si_suffixes(joints_name, joint_columns, robot)
    settings.speed_limits(robot.joints)  # a missing limit fails before the files are read
    wanted = list(robot.joints.columns if joint_columns is None else joint_columns)
    t_joint, q, joint_lines, joint_comments = _read_log(joints_name, wanted, others_allowed=joint_columns is not None, what="joint log")
    _check_order(joints_name, t_joint, joint_lines, strict=True, what="joint log")
    t_wrench, wrench, wrench_lines, wrench_comments = _read_log(wrench_name, list(WRENCH_COLUMNS), others_allowed=False, what="wrench log")
    _check_order(wrench_name, t_wrench, wrench_lines, strict=False, what="wrench log")
    if joint_columns is None:
        q = q * robot.joints.to_si
    span_j = f"{format_number(t_joint[0])} s to {format_number(t_joint[-1])} s"
    span_w = f"{format_number(t_wrench[0])} s to {format_number(t_wrench[-1])} s"
    if t_wrench[-1] < t_joint[0] or t_wrench[0] > t_joint[-1]:
        raise InputError(f"{wrench_name}: no time in common with the joint log: wrench {span_w}, joints {span_j}")
    comments = [
        f"recorded from time-series logs: joints {_one_line(joints_name)}, wrench {_one_line(wrench_name)}",
        f"joints: {len(t_joint)} rows, {span_j}; columns {', '.join(wanted)}"
        + ("" if joint_columns is None else " (rad, m for prismatic joints)")
        + f" for joints {', '.join(robot.joints.names)}; speed from positions",
        f"wrench: {len(t_wrench)} rows, {span_w}",
        "t_s: the wrench log's own times",
        *(f"joint log: {_one_line(c)}" for c in joint_comments if c),
        *(f"wrench log: {_one_line(c)}" for c in wrench_comments if c),
    ]
    return recording_from_still_windows(
        t_joint,
        q,
        t_wrench,
        wrench,
        robot.joints,
        settings,
        comments=comments,
        joint_source=(joints_name, ""),
        wrench_source=(wrench_name, "in the wrench log"),
    )
