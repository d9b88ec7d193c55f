"""Recorded calibration data: the recording CSV, and ROS bags turned into it.

A *recording* is what the robot measured: ``n`` configurations, each a joint
vector, and ``M >= n`` wrench samples read by the F/T sensor (sensor frame,
``[Fx, Fy, Fz, Tx, Ty, Tz]``), each sample belonging to one configuration. It
is the measured counterpart of the simulated wrenches of :mod:`wrenchcal.simulate`
(DESIGN.md "The pipeline": measurements, recorded on the robot).

The recording CSV (``docs/recording.md``) has one row per sample::

    config_id, q1_mm, q2_deg, ..., q6_deg, Fx_N, Fy_N, Fz_N, Tx_Nm, Ty_Nm, Tz_Nm[, t_s]

A configuration's joints are the mean of its rows, taken in file units; rows of
one ``config_id`` must agree within ``joint_tolerance`` (mm or deg).

A ROS bag becomes a recording by finding the windows where the robot stands
still (:func:`still_windows`). On the joint-state samples ``(t_k, q_k)`` sorted
by header stamp, joint ``j`` moves on the interval ``[t_k, t_{k+1}]`` at

    v_kj = |q_{k+1,j} − q_kj| / (t_{k+1} − t_k)

(and, where every message carries velocities, the larger of that and the
reported ``|v|`` at both ends). An interval is *still* when ``v_kj`` is below
the joint's limit for every joint; a maximal run of still intervals spanning
``[t_a, t_b]`` with ``t_b − t_a >= min_still_s`` is a still window, used from
``t_a + settle_s`` to ``t_b``. Each window is one configuration: its joints are
the mean joint-state position inside it, its samples the wrench messages whose
header stamp lies inside it.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from wrenchcal.io import InputError, format_number, read_table, write_table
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
_SPEED_UNITS = {"length": "m/s", "angle": "rad/s"}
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
        if q.ndim != 2 or q.shape[0] != n or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite with shape ({n}, n_joints), got shape {q.shape}")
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
        if wrench.shape != (m, 6) or not np.all(np.isfinite(wrench)):
            raise ValueError(f"wrench must be finite with shape ({m}, 6), got shape {wrench.shape}")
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
    try:
        with open(name, encoding="utf-8", newline="") as stream:
            lines = stream.read().splitlines()
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{name}: cannot read: {_one_line(str(exc))}") from None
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
    """

    max_joint_speed: Mapping[str, float] = field(default_factory=_default_speeds)
    min_still_s: float = 1.0
    settle_s: float = 0.5
    min_samples: int = 10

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


def still_windows(t: Array, q: Array, joints: JointSpec, settings: StillnessSettings = StillnessSettings(), velocity: Array | None = None) -> Array:
    """Windows of a joint trajectory where every joint stands still (module docstring).

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times, s, strictly increasing.
    q : ndarray, shape (K, n_joints)
        Joint positions, SI (m, rad). A non-finite value makes the intervals on
        either side of its sample moving.
    joints : JointSpec
        Kinds of the joints, for the speed limits.
    settings : StillnessSettings
        Speed limits, shortest window and settle time.
    velocity : ndarray, shape (K, n_joints), optional
        Reported joint velocities, m/s or rad/s; an interval is still only if
        they are below the limit at both of its ends too.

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
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    n_joints = len(joints)
    if t.ndim != 1 or q.shape != (t.size, n_joints):
        raise ValueError(f"t must have shape (K,) and q shape (K, {n_joints}), got {t.shape} and {q.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise ValueError("t must be finite and strictly increasing")
    limits = settings.speed_limits(joints)
    with np.errstate(invalid="ignore"):
        speed = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
        if velocity is not None:
            reported = np.abs(np.asarray(velocity, dtype=float))
            if reported.shape != q.shape:
                raise ValueError(f"velocity must have the shape of q {q.shape}, got {reported.shape}")
            speed = np.maximum(speed, np.maximum(reported[:-1], reported[1:]))
        still = np.all(speed < limits, axis=1)
    edges = np.diff(np.concatenate(([0], still.astype(np.int8), [0])))
    first = t[np.flatnonzero(edges == 1)]
    last = t[np.flatnonzero(edges == -1)]
    keep = last - first >= settings.min_still_s
    return np.column_stack([first[keep] + settings.settle_s, last[keep]])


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


def _stamp(message: object) -> int:
    stamp = message.header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) * _NS + int(stamp.nanosec)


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
    velocities: list[Array | None] = []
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
                message = reader.deserialize(raw, connection.msgtype)
                stamp = _stamp(message)
                earliest = stamp if earliest is None else min(earliest, stamp)
                if connection.topic == wrench_topic:
                    force, torque = message.wrench.force, message.wrench.torque  # type: ignore[attr-defined]
                    wrench_stamps.append(stamp)
                    wrenches.append([force.x, force.y, force.z, torque.x, torque.y, torque.z])
                    frames.add(message.header.frame_id)  # type: ignore[attr-defined]
                    continue
                joint_messages += 1
                names = list(message.name)  # type: ignore[attr-defined]
                position = np.asarray(message.position, dtype=float)  # type: ignore[attr-defined]
                velocity = np.asarray(message.velocity, dtype=float)  # type: ignore[attr-defined]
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
                velocities.append(velocity[index] if velocity.size == len(names) else None)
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
    velocity = None if any(v is None for v in velocities) else np.array(velocities)[distinct]
    wrench_ns = np.array(wrench_stamps, dtype=np.int64)
    wrench = np.array(wrenches, dtype=float)
    finite = np.all(np.isfinite(wrench), axis=1)
    order_w = np.argsort(wrench_ns, kind="stable")
    order_w = order_w[finite[order_w]]
    return _BagStreams(
        origin=int(earliest),  # type: ignore[arg-type]  # both topics have messages
        joint_stamps=joint_ns[distinct],
        positions=np.array(positions)[distinct],
        velocity=velocity,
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
        rad, velocities (optional) in m/s and rad/s.
    wrench_topic : str
        Topic of ``geometry_msgs/msg/WrenchStamped`` messages in the sensor
        frame, N and N·m.
    joint_names : sequence of str, optional
        JointState names of the robot's joints, in the robot's order
        (default: ``robot.joints.names``). Messages without all of them are
        skipped.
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
    ValueError
        If ``joint_names`` does not name each of the robot's joints once, or
        ``settings`` has no speed limit for one of their kinds.
    """
    name = os.fspath(bag_path)
    names = tuple(robot.joints.names if joint_names is None else joint_names)
    if len(names) != len(robot.joints) or len(set(names)) != len(names) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"joint_names must be {len(robot.joints)} distinct strings, got {names!r}")
    settings.speed_limits(robot.joints)  # a missing limit fails before the bag is read
    streams = _read_bag(name, joint_topic, wrench_topic, names)
    t_joint = (streams.joint_stamps - streams.origin) * 1e-9
    t_wrench = (streams.wrench_stamps - streams.origin) * 1e-9
    windows = still_windows(t_joint, streams.positions, robot.joints, settings, streams.velocity)
    limits = ", ".join(f"{kind} {speed!r} {_SPEED_UNITS.get(kind, '/s')}" for kind, speed in settings.max_joint_speed.items())
    if not len(windows):
        raise InputError(
            f"{name}: no still window: on topic {joint_topic} the joints never stay below max_joint_speed "
            f"({limits}) for min_still_s {settings.min_still_s!r} s"
        )
    comments = [
        f"recorded from ROS bag {_one_line(name)}",
        f"joints: topic {joint_topic}, names {', '.join(names)}; {streams.positions.shape[0]} of {streams.joint_messages} messages used"
        + ("; speed from positions and reported velocities" if streams.velocity is not None else "; speed from positions"),
        f"wrench: topic {wrench_topic}, frame_id {', '.join(map(repr, streams.wrench_frames))}; {streams.wrench.shape[0]} messages used"
        + (f", {streams.nonfinite_wrenches} with non-finite values left out" if streams.nonfinite_wrenches else ""),
        f"t_s: header stamp minus {streams.origin} ns (the earliest of any message on the two topics)",
        f"stillness: max_joint_speed {limits}; min_still_s {settings.min_still_s!r} s; settle_s {settings.settle_s!r} s; min_samples {settings.min_samples}",
    ]
    q: list[Array] = []
    sample_config: list[NDArray[np.intp]] = []
    samples: list[NDArray[np.intp]] = []
    for start, end in windows:
        inside = np.flatnonzero((t_wrench >= start) & (t_wrench <= end))
        if inside.size < settings.min_samples:
            comments.append(f"left out: still window {start:.3f} s to {end:.3f} s has {inside.size} wrench samples (min_samples {settings.min_samples})")
            continue
        label = f"w{len(q):03d}"
        comments.append(f"{label}: {start:.3f} s to {end:.3f} s, {inside.size} wrench samples")
        sample_config.append(np.full(inside.size, len(q), dtype=np.intp))
        q.append(streams.positions[(t_joint >= start) & (t_joint <= end)].mean(axis=0))
        samples.append(inside)
    if not q:
        raise InputError(
            f"{name}: no still window with at least min_samples {settings.min_samples} wrench samples on topic "
            f"{wrench_topic} ({len(windows)} still window(s) found)"
        )
    chosen = np.concatenate(samples)
    return Recording(
        config_ids=tuple(f"w{k:03d}" for k in range(len(q))),
        q=np.array(q),
        sample_config=np.concatenate(sample_config),
        wrench=streams.wrench[chosen],
        t=t_wrench[chosen],
        comments=tuple(comments),
    )
