"""Recorded calibration data: the recording CSV, and ROS bags turned into it.

A *recording* is what the robot measured: ``n`` configurations, each a joint
vector, and ``M >= n`` wrench samples read by the F/T sensor (sensor frame,
``[Fx, Fy, Fz, Tx, Ty, Tz]``), each sample belonging to one configuration. It
is the measured counterpart of the simulated wrenches of :mod:`wrenchcal.simulate`
(the measurements of the pipeline, recorded on the robot rather than simulated).

The recording CSV (``docs/recording.md``) has one row per sample::

    config_id, q1_mm, q2_deg, ..., q6_deg, Fx_N, Fy_N, Fz_N, Tx_Nm, Ty_Nm, Tz_Nm[, t_s]

A configuration's joints are the mean of its rows, taken in file units; rows of
one ``config_id`` must agree within ``joint_tolerance`` (mm or deg).

A ROS bag (or two time-series logs, :mod:`wrenchcal.timeseries`) becomes a
recording by finding the windows where the robot stands still
(:func:`still_windows`). On the joint samples ``(t_k, q_k)`` sorted by time, a
*span* runs from sample ``a`` to the first sample ``b`` with
``t_b − t_a >= speed_span_s`` (0.1 s), and moves joint ``j`` at

    v_aj = (max_{a<=i<=b} q_ij − min_{a<=i<=b} q_ij) / (t_b − t_a)

The interval ``[t_k, t_{k+1}]`` takes the speeds of the stillest span that
contains it (and, where velocities are reported, the larger of that and the
reported ``|v|`` at both ends, a NaN velocity counting as unknown; an interval
longer than ``max_gap_s`` is moving). Measured over 0.1 s, one encoder count of
flicker does not read as motion, as it would between successive 10 ms samples.
An interval is *still* when every joint is below its limit; a maximal run of
still intervals spanning ``[t_a, t_b]`` with ``t_b − t_a >= min_still_s`` is a
still window, used from ``t_a + settle_s`` to ``t_b``. Each window is one
configuration: its joints are the mean joint position inside it, its samples
the wrench samples whose time lies inside it.

A revolute joint whose log lies within [-π, π] or [0, 2π] (up to
:data:`WRAP_TOLERANCE` of rounding) may be reported wrapped: its positions are
unwrapped first (:func:`numpy.unwrap`: a jump of more than π between successive
samples is taken as a wrap, not as motion), and a window's mean is given in that
range, (-π, π] or [0, 2π). A joint whose log leaves both ranges (a ±360° joint at
200°) is never unwrapped.
"""

from __future__ import annotations

import csv
import math
import os
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Iterator, Mapping, Protocol, Sequence, cast

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import format_items
from wrenchcal.io import InputError, format_number, read_table, read_text, write_table
from wrenchcal.robots.base import WRENCH_COLUMNS, Array, JointSpec, Robot

if TYPE_CHECKING:
    from rosbags.interfaces import TopicInfo

#: Column of the configuration label.
CONFIG_COLUMN = "config_id"
#: Optional column of the sample time, s.
TIME_COLUMN = "t_s"
#: Default tolerance between the joints of rows of one configuration, file units (mm, deg).
JOINT_TOLERANCE = 1e-6

#: ROS message type of the joint topic.
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
#: ROS message type of the wrench topic.
WRENCH_STAMPED_TYPE = "geometry_msgs/msg/WrenchStamped"

_UNIT_WORDS = {"mm": "millimetres", "deg": "degrees", "N": "newtons", "Nm": "newton-metres", "s": "seconds"}
_SI_SPEED_UNITS = {"length": "m/s", "angle": "rad/s"}
_SPEED_UNITS = {"length": ("mm/s", 1000.0), "angle": ("deg/s", 180.0 / math.pi)}  # of _SPEED_OPTIONS: (unit, per SI unit)
_SPEED_OPTIONS = {"length": "--max-speed-mm-s", "angle": "--max-speed-deg-s"}
_NS = 1_000_000_000


def _one_line(text: str) -> str:
    """``text`` with its whitespace runs (line breaks included) collapsed to single spaces."""
    return " ".join(text.split())


def _has_line_break(text: str) -> bool:
    return len((text + "x").splitlines()) > 1


def _readonly(array: NDArray) -> NDArray:
    array = np.array(array)
    array.setflags(write=False)
    return array


# -- the recording ---------------------------------------------------------------
@dataclass(frozen=True)
class Recording:
    """Wrench samples recorded in ``n`` configurations.

    Attributes
    ----------
    config_ids : tuple of str, length n
        Labels of the configurations, in order of first appearance; non-empty,
        distinct, without surrounding whitespace or line breaks.
    q : ndarray, shape (n, n_joints)
        Joints of each configuration, SI (m, rad).
    sample_config : ndarray of int, shape (M,)
        Configuration index (row of ``q``) of each sample; every configuration
        has at least one sample.
    wrench : ndarray, shape (M, 6)
        Measured wrench of each sample in the sensor frame
        ``[Fx, Fy, Fz, Tx, Ty, Tz]``, N and N·m.
    t : ndarray, shape (M,), or None
        Time of each sample, s (any origin; not necessarily increasing).
    comments : tuple of str
        Free-text provenance lines (a file's ``#`` lines), without line breaks.

    Raises
    ------
    ValueError
        On construction, for inconsistent shapes, non-finite values, or labels
        that break the rules above.
    """

    config_ids: tuple[str, ...]
    q: Array
    sample_config: NDArray[np.intp]
    wrench: Array
    t: Array | None = None
    comments: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        ids = tuple(self.config_ids)
        for cid in ids:
            if not isinstance(cid, str) or not cid or cid != cid.strip() or _has_line_break(cid):
                raise ValueError(f"config_ids must be non-empty one-line strings without surrounding whitespace, got {cid!r}")
        if len(set(ids)) != len(ids):
            raise ValueError("config_ids must be distinct")
        n = len(ids)
        q = np.asarray(self.q, dtype=float)
        if q.ndim != 2 or q.shape[0] != n:
            raise ValueError(f"q must be of shape ({n}, n_joints), got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite: non-finite joints in configurations {format_items(np.flatnonzero(~np.all(np.isfinite(q), axis=1)).tolist())}")
        sample_config = np.asarray(self.sample_config)
        if sample_config.ndim != 1 or sample_config.size == 0 or sample_config.dtype.kind not in "iu":
            raise ValueError(f"sample_config must be a non-empty integer array of shape (M,), got {sample_config.dtype} {sample_config.shape}")
        sample_config = sample_config.astype(np.intp)
        if sample_config.min() < 0 or sample_config.max() >= n:
            raise ValueError(f"sample_config must index the {n} configurations")
        if np.any(np.bincount(sample_config, minlength=n) == 0):
            raise ValueError("every configuration needs at least one sample")
        m = sample_config.size
        wrench = np.asarray(self.wrench, dtype=float)
        if wrench.shape != (m, 6):
            raise ValueError(f"wrench must be of shape ({m}, 6), got shape {wrench.shape}")
        if not np.all(np.isfinite(wrench)):
            raise ValueError(f"wrench must be finite: non-finite values in samples {format_items(np.flatnonzero(~np.all(np.isfinite(wrench), axis=1)).tolist())}")
        t = None
        if self.t is not None:
            t = np.asarray(self.t, dtype=float)
            if t.shape != (m,) or not np.all(np.isfinite(t)):
                raise ValueError(f"t must be None or finite with shape ({m},), got shape {t.shape}")
        comments = tuple(self.comments)
        if any(not isinstance(c, str) or _has_line_break(c) for c in comments):
            raise ValueError("comments must be strings without line breaks")
        object.__setattr__(self, "config_ids", ids)
        object.__setattr__(self, "q", _readonly(q))
        object.__setattr__(self, "sample_config", _readonly(sample_config))
        object.__setattr__(self, "wrench", _readonly(wrench))
        object.__setattr__(self, "t", None if t is None else _readonly(t))
        object.__setattr__(self, "comments", comments)

    @property
    def counts(self) -> NDArray[np.intp]:
        """Number of samples of each configuration, shape ``(n,)``."""
        return np.bincount(self.sample_config, minlength=len(self.config_ids))

    @property
    def mean_wrench(self) -> Array:
        """Mean wrench of each configuration, shape ``(n, 6)``, N and N·m."""
        sums = np.zeros((len(self.config_ids), 6))
        np.add.at(sums, self.sample_config, self.wrench)
        return sums / self.counts[:, None]

    def samples_of(self, k: int) -> Array:
        """Wrench samples of configuration ``k``, shape ``(counts[k], 6)``, N and N·m.

        Raises
        ------
        IndexError
            If ``k`` is not in ``range(n)``.
        """
        if not 0 <= k < len(self.config_ids):
            raise IndexError(f"configuration {k} out of range: the recording has {len(self.config_ids)}")
        return self.wrench[self.sample_config == k]


# -- the recording CSV -----------------------------------------------------------
def _columns(joints: JointSpec) -> tuple[list[str], list[str]]:
    """Required and optional columns of a recording CSV."""
    return [CONFIG_COLUMN, *joints.columns, *WRENCH_COLUMNS], [TIME_COLUMN]


def _layout(name: str) -> tuple[list[str], list[int]]:
    """The header and the line number of each data row, split as ``read_table`` splits them.

    Returns
    -------
    header : list of str
        Column names (empty for a file without a header).
    data_lines : list of int
        1-based line of the start of each non-blank data row.

    Raises
    ------
    InputError
        Missing or unreadable file, or a line the ``csv`` module refuses (such
        as a field over its size limit).
    """
    lines = read_text(name).splitlines()  # bounded: a regular file within MAX_INPUT_BYTES
    start = 0
    while start < len(lines) and (lines[start].startswith("#") or not lines[start].strip()):
        start += 1
    reader = csv.reader(lines[start:])
    header: list[str] | None = None
    data_lines: list[int] = []
    consumed = 0
    try:
        for row in reader:
            first_line = start + consumed + 1
            consumed = reader.line_num
            if header is None:
                header = [cell.strip() for cell in row]
            elif any(cell.strip() for cell in row):
                data_lines.append(first_line)
    except csv.Error as exc:
        raise InputError(f"{name}: line {start + reader.line_num}: not CSV: {_one_line(str(exc))}") from None
    return header or [], data_lines


def _check_units(name: str, header: Sequence[str], expected: Sequence[str]) -> None:
    """Reject a known quantity in another unit (``q2_rad`` for ``q2_deg``) with a message naming the unit."""
    by_quantity = {column.partition("_")[0]: column for column in expected if column != CONFIG_COLUMN}
    for column in header:
        wanted = by_quantity.get(column.partition("_")[0])
        if column not in expected and wanted is not None:
            unit = _UNIT_WORDS[wanted.partition("_")[2]]
            raise InputError(f"{name}: column {column}: wrenchcal expects {wanted} ({unit})")


def read_recording(path: str | os.PathLike[str], robot: Robot, *, joint_tolerance: float = JOINT_TOLERANCE) -> Recording:
    """Read a recording CSV (``docs/recording.md``).

    Parameters
    ----------
    path : path
        The CSV file.
    robot : Robot
        Gives the joint columns, e.g. ``q1_mm, q2_deg, ..., q6_deg``.
    joint_tolerance : float
        Largest difference, in file units (mm or deg), between a joint of a row
        and the same joint in the first row of its ``config_id``.

    Returns
    -------
    Recording
        Configurations in order of first appearance; each one's joints are the
        mean of its rows (in file units, then converted to SI); samples in file
        order; ``t`` from ``t_s`` if the column is present; the ``#`` lines
        before the header as comments.

    Raises
    ------
    InputError
        Missing, unreadable or empty file; no data rows; unknown, missing,
        duplicated or wrong-unit columns; a ragged row; a number cell that is
        empty, text, NaN or infinite; an empty ``config_id``; rows of one
        ``config_id`` whose joints differ by more than ``joint_tolerance``.
    ValueError
        If ``joint_tolerance`` is negative or not finite.
    """
    if not (math.isfinite(joint_tolerance) and joint_tolerance >= 0.0):
        raise ValueError(f"joint_tolerance must be finite and >= 0, got {joint_tolerance!r}")
    name = os.fspath(path)
    required, optional = _columns(robot.joints)
    header, lines = _layout(name)
    _check_units(name, header, required + optional)
    numbers, texts, comments = read_table(name, required, optional, text_columns=[CONFIG_COLUMN])
    labels = texts[CONFIG_COLUMN]
    index: dict[str, int] = {}
    first: list[int] = []
    for row, (line, label) in enumerate(zip(lines, labels)):
        if not label:
            raise InputError(f"{name}: line {line}: column {CONFIG_COLUMN}: empty configuration label")
        if label not in index:
            index[label] = len(index)
            first.append(row)
    sample_config = np.array([index[label] for label in labels], dtype=np.intp)
    joints_file = np.column_stack([numbers[column] for column in robot.joints.columns])
    first_row = np.array(first, dtype=np.intp)
    reference = joints_file[first_row[sample_config]]
    with np.errstate(over="ignore"):  # joints far apart differ by inf: beyond any tolerance
        deviation = joints_file - reference
    beyond = np.argwhere(np.abs(deviation) > joint_tolerance)
    if beyond.size:
        row, col = beyond[0]
        column = robot.joints.columns[col]
        label = labels[row]
        raise InputError(
            f"{name}: config_id {label!r}: line {lines[row]} column {column} = {format_number(joints_file[row, col])} "
            f"differs from line {lines[first_row[index[label]]]} ({format_number(reference[row, col])}) by more than "
            f"joint_tolerance {format_number(joint_tolerance)}"
        )
    mean_deviation = np.zeros_like(joints_file[first_row])
    np.add.at(mean_deviation, sample_config, deviation)
    counts = np.bincount(sample_config)
    q_file = joints_file[first_row] + mean_deviation / counts[:, None]
    return Recording(
        config_ids=tuple(index),
        q=q_file * robot.joints.to_si,
        sample_config=sample_config,
        wrench=np.column_stack([numbers[column] for column in WRENCH_COLUMNS]),
        t=numbers.get(TIME_COLUMN),
        comments=tuple(comments),
    )


def write_recording(path: str | os.PathLike[str], recording: Recording, robot: Robot, comments: Sequence[str] = ()) -> None:
    """Write ``recording`` as a recording CSV, atomically.

    One row per sample, in the order of the recording; joints in file units
    (mm, deg); the ``t_s`` column only if ``recording.t`` is set; as ``#``
    lines before the header, ``recording.comments`` followed by ``comments``.
    Numbers use the shortest round-trip text, so reading the file back gives
    a recording equal to ``recording`` (joints: exactly for one that was read
    from a file; within one unit in the last place for joints computed in SI).

    Raises
    ------
    ValueError
        If the recording's joints do not match ``robot``, or a comment has a
        line break.
    """
    if recording.q.shape[1] != len(robot.joints):
        raise ValueError(f"recording has {recording.q.shape[1]} joints, robot {robot.name!r} has {len(robot.joints)}")
    extra = tuple(comments)
    if any(_has_line_break(c) for c in extra):
        raise ValueError("comments must not contain line breaks")
    q_file = (recording.q / robot.joints.to_si)[recording.sample_config]
    columns: dict[str, Sequence[object] | Array] = {CONFIG_COLUMN: [recording.config_ids[k] for k in recording.sample_config]}
    columns.update({column: q_file[:, j] for j, column in enumerate(robot.joints.columns)})
    columns.update({column: recording.wrench[:, j] for j, column in enumerate(WRENCH_COLUMNS)})
    if recording.t is not None:
        columns[TIME_COLUMN] = recording.t
    write_table(path, columns, comments=recording.comments + extra)


# -- ROS bags ----------------------------------------------------------------------
def _default_speeds() -> Mapping[str, float]:
    return MappingProxyType({"length": 1e-3, "angle": 5e-3})


@dataclass(frozen=True)
class StillnessSettings:
    """How :func:`still_windows` and :func:`bag_to_recording` find where the robot stands still.

    Attributes
    ----------
    max_joint_speed : mapping of str to float
        Speed below which a joint counts as still, by joint kind
        (:attr:`JointSpec.kinds <wrenchcal.robots.base.JointSpec.kinds>`):
        ``"length"`` (prismatic) in m/s, ``"angle"`` (revolute) in rad/s.
        Default 1 mm/s and 5 mrad/s (0.29 °/s).
    min_still_s : float
        Shortest still window, settle time included, s (> ``settle_s``).
    settle_s : float
        Time left out at the start of each window while the structure and the
        sensor settle, s (>= 0).
    min_samples : int
        Fewest wrench samples a window needs to become a configuration (>= 1);
        a window with fewer is left out and named in the recording's comments.
    speed_span_s : float
        Time span over which a joint's speed is measured, s (>= 0): the spread
        (largest minus smallest position) over the span divided by its
        duration. Over 0.1 s, a reading flickering by one encoder count of
        1e-4 rad reads 1e-3 rad/s, not the 1e-2 rad/s of 10 ms differences.
        0 gives the difference between successive samples.
    max_gap_s : float
        Longest time between two joint samples that can lie inside a still
        window, s (> 0; default ``inf``: no limit). A longer gap is moving:
        nothing says what the robot did meanwhile.
    """

    max_joint_speed: Mapping[str, float] = field(default_factory=_default_speeds)
    min_still_s: float = 1.0
    settle_s: float = 0.5
    min_samples: int = 10
    speed_span_s: float = 0.1
    max_gap_s: float = math.inf

    def __post_init__(self) -> None:
        speeds = dict(self.max_joint_speed)
        for kind, value in speeds.items():
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"max_joint_speed[{kind!r}] must be a finite number > 0, got {value!r}")
        object.__setattr__(self, "max_joint_speed", MappingProxyType({kind: float(value) for kind, value in speeds.items()}))
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0.0):
            raise ValueError(f"settle_s must be finite and >= 0, got {self.settle_s!r}")
        if not (math.isfinite(self.min_still_s) and self.min_still_s > self.settle_s):
            raise ValueError(f"min_still_s must be finite and > settle_s ({self.settle_s!r}), got {self.min_still_s!r}")
        if isinstance(self.min_samples, bool) or not isinstance(self.min_samples, (int, np.integer)) or self.min_samples < 1:
            raise ValueError(f"min_samples must be an integer >= 1, got {self.min_samples!r}")
        if not (math.isfinite(self.speed_span_s) and self.speed_span_s >= 0.0):
            raise ValueError(f"speed_span_s must be finite and >= 0, got {self.speed_span_s!r}")
        if not self.max_gap_s > 0.0:
            raise ValueError(f"max_gap_s must be > 0 (inf for no limit), got {self.max_gap_s!r}")

    def speed_limits(self, joints: JointSpec) -> Array:
        """Speed limit of each joint, shape ``(n_joints,)``, m/s or rad/s.

        Raises
        ------
        ValueError
            If ``max_joint_speed`` has no limit for the kind of one of the joints.
        """
        missing = [f"{kind!r} (joint {name})" for name, kind in zip(joints.names, joints.kinds) if kind not in self.max_joint_speed]
        if missing:
            raise ValueError(f"max_joint_speed has no limit for joint kind {', '.join(missing)}")
        return np.array([self.max_joint_speed[kind] for kind in joints.kinds])


def _speeds_on_intervals(t: Array, q: Array, limits: Array, settings: StillnessSettings, velocity: Array | None) -> Array:
    """Speed of every joint on every interval ``[t_k, t_{k+1}]``, shape ``(K - 1, n_joints)``, m/s or rad/s.

    The span starting at sample ``a`` ends at the first sample ``b > a`` with
    ``t_b - t_a >= speed_span_s``; a span reaching past the last sample does
    not count. A span's speed of joint ``j`` is the spread (largest minus
    smallest ``q_j`` over samples ``a..b``) divided by ``t_b - t_a``; a
    non-finite position inside makes it ``inf``. An interval takes the speeds
    of the stillest span containing it (smallest largest ratio speed/limit);
    an interval no span contains is ``inf``. Reported velocities raise the
    speed to the larger ``|v|`` at the interval's two ends (a NaN velocity is
    unknown and raises nothing); an interval longer than ``max_gap_s`` is ``inf``.
    """
    k_samples, n_joints = q.shape
    if k_samples < 2:
        return np.empty((0, n_joints))
    tt = t - t[0]
    intervals = np.arange(k_samples - 1)
    ends = np.maximum(np.searchsorted(tt, tt[:-1] + settings.speed_span_s * (1.0 - 1e-6), side="left"), intervals + 1)
    full = ends < k_samples
    ends_c = np.minimum(ends, k_samples - 1)
    hi = q[:-1].copy()
    lo = q[:-1].copy()
    longest = int(np.max(ends_c - intervals))
    for d in range(1, longest + 1):
        inside = (intervals + d <= ends_c)[:, None]
        rows = q[np.minimum(intervals + d, k_samples - 1)]
        hi = np.where(inside, np.maximum(hi, rows), hi)  # np.maximum keeps a NaN
        lo = np.where(inside, np.minimum(lo, rows), lo)
    with np.errstate(invalid="ignore"):
        span_speed = (hi - lo) / (tt[ends_c] - tt[:-1])[:, None]
    span_speed[~np.isfinite(span_speed) | ~full[:, None]] = np.inf
    span_ratio = np.max(span_speed / limits, axis=1)
    best = np.full(k_samples - 1, np.inf)
    choice = intervals.copy()
    for d in range(longest):  # the spans containing interval k start at k, k - 1, ..., k - longest + 1
        start = intervals - d
        start_c = np.maximum(start, 0)
        ratio = np.where((start >= 0) & (ends[start_c] >= intervals + 1), span_ratio[start_c], np.inf)
        better = ratio < best
        best = np.where(better, ratio, best)
        choice = np.where(better, start_c, choice)
    speed = span_speed[choice]
    if velocity is not None:  # np.fmax skips a NaN: an unknown velocity leaves the speed from the positions
        reported = np.abs(velocity)
        speed = np.fmax(speed, np.fmax(reported[:-1], reported[1:]))
    speed[np.diff(t) > settings.max_gap_s] = np.inf
    return speed


def still_windows(t: Array, q: Array, joints: JointSpec, settings: StillnessSettings = StillnessSettings(), velocity: Array | None = None) -> Array:
    """Windows of a joint trajectory where every joint stands still (module docstring).

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times, s, strictly increasing.
    q : ndarray, shape (K, n_joints)
        Joint positions, SI (m, rad); revolute joints are unwrapped (module
        docstring). A non-finite value makes every interval whose speed span
        holds its sample moving.
    joints : JointSpec
        Kinds of the joints, for the speed limits.
    settings : StillnessSettings
        Speed limits, speed span, largest gap, shortest window and settle time.
    velocity : ndarray, shape (K, n_joints), optional
        Reported joint velocities, m/s or rad/s, NaN where unknown; an interval
        is still only if the known ones are below the limit at both of its
        ends too.

    Returns
    -------
    windows : ndarray, shape (W, 2)
        ``[start, end]`` of each window in time order, s: ``start`` is the
        window's first sample time plus ``settle_s``, ``end`` its last sample time.

    Raises
    ------
    ValueError
        On shapes that do not match, or times that are not finite and increasing.
    """
    t, q, velocity = _check_trajectory(t, q, joints, velocity)
    limits = settings.speed_limits(joints)
    still = np.all(_speeds_on_intervals(t, q, limits, settings, velocity) < limits, axis=1)
    first, last = _runs(t, still)
    keep = last - first >= settings.min_still_s
    return np.column_stack([first[keep] + settings.settle_s, last[keep]])


def _check_trajectory(t: Array, q: Array, joints: JointSpec, velocity: Array | None) -> tuple[Array, Array, Array | None]:
    """``t``, ``q`` and ``velocity`` as float arrays of matching shapes, ``q`` unwrapped (:func:`_unwrapped`).

    Raises
    ------
    ValueError
        As :func:`still_windows`.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    n_joints = len(joints)
    if t.ndim != 1 or q.shape != (t.size, n_joints):
        raise ValueError(f"t must have shape (K,) and q shape (K, {n_joints}), got {t.shape} and {q.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise ValueError("t must be finite and strictly increasing")
    if velocity is not None:
        velocity = np.asarray(velocity, dtype=float)
        if velocity.shape != q.shape:
            raise ValueError(f"velocity must have the shape of q {q.shape}, got {velocity.shape}")
    return t, _unwrapped(q, joints), velocity


#: Rounding allowed at the ends of a wrapped joint's range, rad: a log written with six
#: decimals holds 3.141593 > π, float32 holds 3.1415927.
WRAP_TOLERANCE = 1e-5


def _wrapped_range(values: Array) -> tuple[float, float] | None:
    """The range a revolute joint's log is wrapped into, ``(-π, π)`` or ``(0, 2π)``, or None.

    A log whose finite values all lie within [-π, π] (or [0, 2π]), up to
    :data:`WRAP_TOLERANCE`, may come from a driver that wraps the angle; any
    other log (a ±360° joint at 200°) does not, and is never unwrapped.
    """
    finite = values[np.isfinite(values)]
    if np.all(np.abs(finite) <= math.pi + WRAP_TOLERANCE):
        return (-math.pi, math.pi)
    if np.all((finite >= -WRAP_TOLERANCE) & (finite <= 2.0 * math.pi + WRAP_TOLERANCE)):
        return (0.0, 2.0 * math.pi)
    return None


def _wrapped_joints(q: Array, joints: JointSpec) -> Iterator[tuple[int, tuple[float, float]]]:
    """``(j, range)`` of each revolute joint whose positions ``q[:, j]`` are wrapped into ``range`` (:func:`_wrapped_range`)."""
    for j in np.flatnonzero(np.array(joints.kinds) == "angle"):
        wrapped = _wrapped_range(q[:, j])
        if wrapped is not None:
            yield int(j), wrapped


def _unwrapped(q: Array, joints: JointSpec) -> Array:
    """``q`` with each wrapped revolute joint (:func:`_wrapped_range`) unwrapped over its finite positions (jumps over π)."""
    q = np.array(q, dtype=float)
    for j, _ in _wrapped_joints(q, joints):
        finite = np.isfinite(q[:, j])
        q[finite, j] = np.unwrap(q[finite, j])
    return q


def _into_range(means: Array, q: Array, joints: JointSpec) -> Array:
    """``means`` of unwrapped positions, each wrapped revolute joint turned by whole turns into its log's range.

    Parameters
    ----------
    means : ndarray, shape (W, n_joints)
        Mean positions of the windows, from :func:`_unwrapped` positions.
    q : ndarray, shape (K, n_joints)
        The positions as given: a joint wrapped into [-π, π] (:func:`_wrapped_range`,
        rounding allowed) gets its means in (-π, π], one wrapped into [0, 2π] in
        [0, 2π); other joints keep theirs.
    joints : JointSpec

    Returns
    -------
    ndarray, shape (W, n_joints)
    """
    means = np.array(means, dtype=float)
    turn = 2.0 * math.pi
    for j, (low, high) in _wrapped_joints(q, joints):
        mean = means[:, j]
        if low < 0.0:
            outside = ~((mean > low) & (mean <= high))
            mean[outside] = high - np.mod(high - mean[outside], turn)
        else:
            outside = ~((mean >= low) & (mean < high))
            mean[outside] = np.mod(mean[outside], turn)
    return means


def _runs(t: Array, still: NDArray[np.bool_]) -> tuple[Array, Array]:
    """First and last sample time of each maximal run of still intervals."""
    edges = np.diff(np.concatenate(([0], still.astype(np.int8), [0])))
    return t[np.flatnonzero(edges == 1)], t[np.flatnonzero(edges == -1)]


def _why_not_still(t: Array, q: Array, joints: JointSpec, settings: StillnessSettings, velocity: Array | None) -> str:
    """Why :func:`still_windows` found nothing, and the command-line option to change; short, the cause first.

    The cause is what moves in the stillest stretch, the run of intervals
    lasting at least ``min_still_s`` whose largest speed/limit ratio is
    smallest: its fastest joint and that joint's speed against
    ``max_joint_speed``, or a gap over ``max_gap_s``; then the longest still
    stretch (shorter than ``min_still_s``), or ``never still``.
    """
    t, q, velocity = _check_trajectory(t, q, joints, velocity)
    if not t.size:
        return "no joint samples"
    if t[-1] - t[0] < settings.min_still_s:
        return f"the joint samples last only {t[-1] - t[0]:.3g} s < min_still_s {settings.min_still_s!r} s; lower --min-still-s"
    limits = settings.speed_limits(joints)
    speed = _speeds_on_intervals(t, q, limits, settings, velocity)
    ratio = np.max(speed / limits, axis=1)
    first, last = _runs(t, ratio < 1.0)
    # sliding maximum of ratio over the intervals i..e_i - 1, e_i the first sample >= t_i + min_still_s
    stops = np.searchsorted(t, t[:-1] + settings.min_still_s * (1.0 - 1e-9), side="left")
    best_value, best_at = math.inf, -1
    window: deque[int] = deque()  # indices of intervals, ratio decreasing
    right = 0
    for i in range(t.size - 1):
        if stops[i] >= t.size:
            break
        while right < stops[i]:
            while window and ratio[window[-1]] <= ratio[right]:
                window.pop()
            window.append(right)
            right += 1
        while window[0] < i:
            window.popleft()
        if ratio[window[0]] < best_value or best_at < 0:
            best_value, best_at = float(ratio[window[0]]), window[0]
    stretch = f"still for at most {float(np.max(last - first)):.3g} s" if first.size else "never still"
    gap = t[best_at + 1] - t[best_at]
    if gap > settings.max_gap_s:
        return f"a {gap:.3g} s gap between joint samples > max_gap_s {settings.max_gap_s!r} s in the stillest {settings.min_still_s!r} s; {stretch}; raise --max-gap-s"
    j = int(np.argmax(speed[best_at] / limits))
    name, value, kind = joints.names[j], speed[best_at, j], joints.kinds[j]
    if not math.isfinite(value):
        return f"{name} speed unknown (a position or velocity not finite) in the stillest {settings.min_still_s!r} s; {stretch}"
    unit, per_si = _SPEED_UNITS.get(kind, ("/s", 1.0))  # in the unit of the option named last
    other = "lower --min-still-s" if first.size else "--speed-span-s"
    return (
        f"{name} at {value * per_si:.3g} {unit} > max_joint_speed {limits[j] * per_si:.3g} {unit} in the stillest {settings.min_still_s!r} s; {stretch}; "
        f"raise {_SPEED_OPTIONS.get(kind, 'max_joint_speed')} or {other}"
    )


@dataclass(frozen=True)
class _BagStreams:
    """The two topics of a bag as arrays, sorted by header stamp (ns since the epoch)."""

    origin: int
    joint_stamps: NDArray[np.int64]
    positions: Array
    velocity: Array | None
    joint_messages: int
    wrench_stamps: NDArray[np.int64]
    wrench: Array
    wrench_frames: tuple[str, ...]
    nonfinite_wrenches: int


class _Time(Protocol):
    sec: int
    nanosec: int


class _Header(Protocol):
    stamp: _Time
    frame_id: str


class _Vector3(Protocol):
    x: float
    y: float
    z: float


class _Wrench(Protocol):
    force: _Vector3
    torque: _Vector3


class _WrenchStamped(Protocol):
    """The fields read of a ``geometry_msgs/msg/WrenchStamped``."""

    header: _Header
    wrench: _Wrench


class _JointState(Protocol):
    """The fields read of a ``sensor_msgs/msg/JointState`` (arrays are numpy arrays in rosbags)."""

    header: _Header
    name: Sequence[str]
    position: Sequence[float]
    velocity: Sequence[float]


def _stamp(message: _WrenchStamped | _JointState) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def _seconds(stamps: NDArray[np.int64], origin: int) -> Array:
    """Nanosecond stamps as seconds after ``origin``."""
    return ((stamps - origin) * 1e-9).astype(np.float64, copy=False)


def _check_topics(name: str, topics: Mapping[str, TopicInfo], wanted: Sequence[tuple[str, str]]) -> None:
    """Each wanted topic is in the bag, carries the wanted type, and has messages."""
    have = ", ".join(f"{topic} ({info.msgtype})" for topic, info in sorted(topics.items())) or "none"
    for topic, msgtype in wanted:
        if topic not in topics:
            raise InputError(f"{name}: no topic {topic!r}; the bag has: {have}")
        types = sorted({connection.msgtype for connection in topics[topic].connections})
        if types != [msgtype]:
            raise InputError(f"{name}: topic {topic} carries {', '.join(types)}, expected {msgtype}")
        if topics[topic].msgcount == 0:
            raise InputError(f"{name}: topic {topic} has no messages")


def _read_bag(name: str, joint_topic: str, wrench_topic: str, joint_names: tuple[str, ...]) -> _BagStreams:
    """Read the joint and wrench topics of a ROS 1 or ROS 2 bag (raises InputError as :func:`bag_to_recording`)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(name)
    if not path.exists():
        raise InputError(f"{name}: no such bag file or folder")
    joint_stamps: list[int] = []
    positions: list[Array] = []
    velocities: list[Array] = []
    seen_names: set[str] = set()
    joint_messages = 0
    earliest: int | None = None
    wrench_stamps: list[int] = []
    wrenches: list[list[float]] = []
    frames: set[str] = set()
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            _check_topics(name, reader.topics, [(joint_topic, JOINT_STATE_TYPE), (wrench_topic, WRENCH_STAMPED_TYPE)])
            connections = [c for c in reader.connections if c.topic in (joint_topic, wrench_topic)]
            for connection, _, raw in reader.messages(connections=connections):
                # rosbags builds message classes at run time; _check_topics has checked each topic's type
                message = reader.deserialize(raw, connection.msgtype)
                if connection.topic == wrench_topic:
                    wrench_message = cast(_WrenchStamped, message)
                    stamp = _stamp(wrench_message)
                    earliest = stamp if earliest is None else min(earliest, stamp)
                    force, torque = wrench_message.wrench.force, wrench_message.wrench.torque
                    wrench_stamps.append(stamp)
                    wrenches.append([force.x, force.y, force.z, torque.x, torque.y, torque.z])
                    frames.add(wrench_message.header.frame_id)
                    continue
                joint_message = cast(_JointState, message)
                stamp = _stamp(joint_message)
                earliest = stamp if earliest is None else min(earliest, stamp)
                joint_messages += 1
                names = list(joint_message.name)
                position = np.asarray(joint_message.position, dtype=np.float64)
                velocity = np.asarray(joint_message.velocity, dtype=np.float64)
                if position.size == 0:  # JointState allows messages without positions
                    continue
                if position.size != len(names):
                    raise InputError(f"{name}: topic {joint_topic}: a JointState message has {len(names)} names and {position.size} positions")
                seen_names.update(names)
                column = {joint: i for i, joint in enumerate(names)}
                if not all(joint in column for joint in joint_names):
                    continue
                index = [column[joint] for joint in joint_names]
                joint_stamps.append(stamp)
                positions.append(position[index])
                velocities.append(velocity[index] if velocity.size == len(names) else np.full(len(index), np.nan))  # NaN: unknown
    except (InputError, MemoryError):
        raise
    except Exception as exc:  # a damaged bag makes rosbags raise whatever its parser hits: KeyError, struct.error, sqlite errors...
        detail = _one_line(str(exc))[:300]
        raise InputError(f"{name}: cannot read the bag ({type(exc).__name__}{': ' + detail if detail else ''})") from None
    if not joint_stamps:
        absent = [joint for joint in joint_names if joint not in seen_names]
        there = ", ".join(sorted(seen_names)) or "none"
        if absent:
            raise InputError(f"{name}: topic {joint_topic}: joint name(s) {', '.join(absent)} not in the JointState messages with positions (names there: {there})")
        raise InputError(f"{name}: topic {joint_topic}: no JointState message carries all of {', '.join(joint_names)}")
    for topic, stamps in ((joint_topic, joint_stamps), (wrench_topic, wrench_stamps)):
        if not any(stamps):
            raise InputError(f"{name}: topic {topic}: every header stamp is zero; wrenchcal needs stamped messages")
    joint_ns = np.array(joint_stamps, dtype=np.int64)
    order = np.argsort(joint_ns, kind="stable")
    distinct = order[np.concatenate(([True], np.diff(joint_ns[order]) > 0))]
    joint_velocity = np.array(velocities)[distinct]
    wrench_ns = np.array(wrench_stamps, dtype=np.int64)
    wrench = np.array(wrenches, dtype=float)
    finite = np.all(np.isfinite(wrench), axis=1)
    order_w = np.argsort(wrench_ns, kind="stable")
    order_w = order_w[finite[order_w]]
    return _BagStreams(
        origin=int(earliest),  # type: ignore[arg-type]  # both topics have messages
        joint_stamps=joint_ns[distinct],
        positions=np.array(positions)[distinct],
        velocity=joint_velocity if np.any(np.isfinite(joint_velocity)) else None,
        joint_messages=joint_messages,
        wrench_stamps=wrench_ns[order_w],
        wrench=wrench[order_w],
        wrench_frames=tuple(sorted(frames)),
        nonfinite_wrenches=int(np.count_nonzero(~finite)),
    )


def bag_to_recording(
    bag_path: str | os.PathLike[str],
    robot: Robot,
    *,
    joint_topic: str,
    wrench_topic: str,
    joint_names: Sequence[str] | None = None,
    settings: StillnessSettings = StillnessSettings(),
) -> Recording:
    """Turn a ROS bag into a recording: one configuration per still window.

    Parameters
    ----------
    bag_path : path
        A ROS 1 ``.bag`` file, or a ROS 2 bag folder, ``.mcap`` or ``.db3`` file.
    robot : Robot
        The robot whose joints the JointState messages carry.
    joint_topic : str
        Topic of ``sensor_msgs/msg/JointState`` messages; positions in m and
        rad, velocities (optional) in m/s and rad/s: where a message has none,
        or a NaN, the speed comes from the positions alone.
    wrench_topic : str
        Topic of ``geometry_msgs/msg/WrenchStamped`` messages in the sensor
        frame, N and N·m.
    joint_names : sequence of str, optional
        JointState names of the robot's joints, in the robot's order
        (default: ``robot.joints.message_names``, the controller's names).
        Messages may list other joints, in any order; messages without all
        of the robot's are skipped.
    settings : StillnessSettings
        How still windows are found (:func:`still_windows`).

    Returns
    -------
    Recording
        Configurations ``"w000"``, ``"w001"``, ... in time order: joints are the
        mean JointState position in the settled window, samples the wrench
        messages whose header stamp lies in it (non-finite ones left out), ``t``
        in s since the earliest header stamp on the two topics. The comments
        record the bag, topics, settings and windows.

    Raises
    ------
    InputError
        Bag missing or unreadable; a topic missing (the message lists the bag's
        topics), of the wrong type or empty; a joint name absent from the
        JointState messages; unstamped messages; no still window with at least
        ``min_samples`` wrench samples.
        Also (an ``InputError`` is a ``ValueError``) if ``joint_names`` does not
        name each of the robot's joints once.
    ValueError
        If ``settings`` has no speed limit for one of the robot's joint kinds.
    """
    name = os.fspath(bag_path)
    names = tuple(robot.joints.message_names if joint_names is None else joint_names)
    if len(names) != len(robot.joints) or len(set(names)) != len(names) or not all(isinstance(n, str) for n in names):
        raise InputError(f"joint_names must be {len(robot.joints)} distinct strings, got {names!r}")
    settings.speed_limits(robot.joints)  # a missing limit fails before the bag is read
    streams = _read_bag(name, joint_topic, wrench_topic, names)
    comments = [
        f"recorded from ROS bag {_one_line(name)}",
        f"joints: topic {joint_topic}, names {', '.join(names)}; {streams.positions.shape[0]} of {streams.joint_messages} messages used"
        + ("; speed from positions and reported velocities" if streams.velocity is not None else "; speed from positions"),
        f"wrench: topic {wrench_topic}, frame_id {', '.join(map(repr, streams.wrench_frames))}; {streams.wrench.shape[0]} messages used"
        + (f", {streams.nonfinite_wrenches} with non-finite values left out" if streams.nonfinite_wrenches else ""),
        f"t_s: header stamp minus {streams.origin} ns (the earliest of any message on the two topics)",
    ]
    return recording_from_still_windows(
        _seconds(streams.joint_stamps, streams.origin),
        streams.positions,
        _seconds(streams.wrench_stamps, streams.origin),
        streams.wrench,
        robot.joints,
        settings,
        velocity=streams.velocity,
        comments=comments,
        joint_source=(name, f"on topic {joint_topic}"),
        wrench_source=(name, f"on topic {wrench_topic}"),
    )


def _span(t: Array) -> str:
    """``first–last`` of sample times, for messages (``none`` when there are none)."""
    return f"{float(t.min()):.6g}–{float(t.max()):.6g}" if t.size else "none"


def recording_from_still_windows(
    t_joint: Array,
    q: Array,
    t_wrench: Array,
    wrench: Array,
    joints: JointSpec,
    settings: StillnessSettings = StillnessSettings(),
    *,
    velocity: Array | None = None,
    comments: Sequence[str] = (),
    joint_source: tuple[str, str] = ("joints", "in the joint samples"),
    wrench_source: tuple[str, str] = ("wrench", "in the wrench samples"),
) -> Recording:
    """Cut a joint trajectory and a wrench stream on the same clock into configurations.

    The common end of :func:`bag_to_recording` and
    :func:`wrenchcal.timeseries.logs_to_recording`: each window of
    :func:`still_windows` becomes a configuration ``"w000"``, ``"w001"``, ...
    whose joints are the mean of the joint samples inside it (revolute joints
    unwrapped, the mean in the range the positions use: module docstring) and
    whose samples are the wrench samples with ``start <= t <= end``. A window
    with fewer than ``min_samples`` of them is left out (and named in the
    comments).

    Parameters
    ----------
    t_joint : ndarray, shape (K,)
        Joint sample times, s, strictly increasing.
    q : ndarray, shape (K, n_joints)
        Joint positions, SI.
    t_wrench : ndarray, shape (M,)
        Wrench sample times on the same clock, s, non-decreasing.
    wrench : ndarray, shape (M, 6)
        Wrench samples, N and N·m, finite.
    joints : JointSpec
    settings : StillnessSettings
    velocity : ndarray, shape (K, n_joints), optional
        Reported joint velocities, NaN where unknown.
    comments : sequence of str
        Provenance lines; the settings and every window are appended.
    joint_source, wrench_source : (str, str)
        ``(name, where)`` of the two streams for error messages, e.g.
        ``("run.bag", "on topic /joint_states")``.

    Returns
    -------
    Recording
        With ``t`` = the wrench sample times.

    Raises
    ------
    InputError
        No still window (the message names the joint that moves in the
        stillest stretch and its speed, or the gap, then the option to change),
        or none with ``min_samples`` wrench samples (the message gives the most
        a window has).
    """
    t_joint = np.asarray(t_joint, dtype=float)
    t_wrench = np.asarray(t_wrench, dtype=float)
    wrench = np.asarray(wrench, dtype=float)
    windows = still_windows(t_joint, q, joints, settings, velocity)
    if not len(windows):
        where = f" {joint_source[1]}" if joint_source[1] else ""
        raise InputError(f"{joint_source[0]}: no still window{where}: {_why_not_still(t_joint, q, joints, settings, velocity)}")
    limits = ", ".join(f"{kind} {speed!r} {_SI_SPEED_UNITS.get(kind, '/s')}" for kind, speed in settings.max_joint_speed.items())
    lines = list(comments)
    lines.append(
        f"stillness: max_joint_speed {limits}; min_still_s {settings.min_still_s!r} s; settle_s {settings.settle_s!r} s; min_samples {settings.min_samples}; "
        f"speed_span_s {settings.speed_span_s!r} s; max_gap_s {settings.max_gap_s!r} s"
    )
    given = np.asarray(q, dtype=float)
    positions = _unwrapped(given, joints)
    config_q: list[Array] = []
    sample_config: list[NDArray[np.intp]] = []
    samples: list[NDArray[np.intp]] = []
    fullest = (0, 0.0)  # wrench samples and duration of the window with the most
    for start, end in windows:
        inside = np.flatnonzero((t_wrench >= start) & (t_wrench <= end))
        fullest = max(fullest, (inside.size, end - start))
        if inside.size < settings.min_samples:
            lines.append(f"left out: still window {start:.3f} s to {end:.3f} s has {inside.size} wrench samples (min_samples {settings.min_samples})")
            continue
        label = f"w{len(config_q):03d}"
        lines.append(f"{label}: {start:.3f} s to {end:.3f} s, {inside.size} wrench samples")
        sample_config.append(np.full(inside.size, len(config_q), dtype=np.intp))
        config_q.append(positions[(t_joint >= start) & (t_joint <= end)].mean(axis=0))
        samples.append(inside)
    if not config_q:
        where = f" {wrench_source[1]}" if wrench_source[1] else ""
        why = f"the fullest of {len(windows)} has {fullest[0]} ({fullest[1]:.3g} s); lower --min-samples" if fullest[0] else (
            f"none of the {len(windows)} holds any; wrench t = {_span(t_wrench)}, joints t = {_span(t_joint)} s (one clock?)"
        )
        raise InputError(f"{wrench_source[0]}: no still window with at least min_samples {settings.min_samples} wrench samples{where}: {why}")
    chosen = np.concatenate(samples)
    return Recording(
        config_ids=tuple(f"w{k:03d}" for k in range(len(config_q))),
        q=_into_range(np.array(config_q), given, joints),
        sample_config=np.concatenate(sample_config),
        wrench=wrench[chosen],
        t=t_wrench[chosen],
        comments=tuple(lines),
    )
