"""Robot description files (TOML): a user's arm, from a URDF or a DH table.

The format (``docs/robots.md``)::

    [robot]
    name = "my_arm"
    urdf = "arm.urdf"            # a URDF, path relative to this file ...
    base_link = "base_link"      # optional, default the URDF's root
    sensor_link = "tool0"        # the link whose frame the sensor measures in
    # ... or a DH table:
    # convention = "dh" | "mdh"
    # dh = [[alpha_deg, a_mm, theta_offset_deg, d_mm], ...]   one row per revolute joint
    # joint_limits_deg = [[lo, hi], ...]                       optional
    # joint_names = ["shoulder_pan_joint", ...]                optional: the controller's names
    # flange_xyz_mm = [0, 0, 107], flange_rpy_deg = [0, 0, 0]  optional: last DH frame -> flange
    [sensor]                     # optional: sensor frame in the sensor_link / flange frame
    xyz_mm = [0, 0, 0]
    rpy_deg = [0, 0, 0]          # URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)
    [mounting]                   # optional: direction of gravity in the base frame
    gravity = [0, 0, -1]
    [tool]
    mass_kg = 1.0                # nominal values, the starting point of a calibration
    cog_mm = [0, 0, 50]          # in the sensor frame
    tcp_mm = [0, 0, 0]           # the point `forward` reports, in the sensor frame
    [workspace]                  # optional: the joint box the pools are drawn from
    joint_ranges_deg = [[lo, hi], ...]   # default: the joint limits (a joint that turns 360° or more: one turn, [-180, 180] where it fits)
    pool_size = 40000
    target_size = 1000
    min_height_mm = 50           # links and tool centre above the mounting plane
    [motion]                     # optional: joint speeds for ordering a plan
    speed_deg_per_s = 60         # every revolute joint (and speed_mm_per_s = 100)
    [tolerances]                 # optional: one-sigma tolerances, the prior of a calibration
    length_mm = 0.5              # defaults: wrenchcal.priors.Tolerances
    angle_deg = 0.1
    mounting_deg = 1.0           # the robot's mounting (direction of gravity)
    cog_mm = 100                 # the tool: wide
    mass_kg = 1.0                # σ of the mass: the larger of this and [tool] mass_kg
    bias_force_N = 100
    bias_torque_Nm = 10
    [tolerances.parameters]      # optional: per parameter, by file key, in its unit
    dtheta2_deg = 0.05

Every error is one :class:`~wrenchcal.io.InputError` line naming the file and
the key. Built-in robots (``ur5e``, ``panda``) are such files in this package.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from wrenchcal.io import InputError
from wrenchcal.params import ParameterSpec
from wrenchcal.priors import Tolerances
from wrenchcal.robots.base import JointSpec
from wrenchcal.robots.chain import Chain, FixedTransform, dh_chain
from wrenchcal.robots.core import gravity_direction_angles
from wrenchcal.robots.serial import SerialArm
from wrenchcal.robots.urdf import chain_from_urdf, rpy_matrix
from wrenchcal.rotations import euler_xyz, euler_xyz_angles
from wrenchcal.workspace import JointBoxWorkspace

_MM = 1e-3
_DEG = math.pi / 180.0
#: Largest robot file read, bytes.
MAX_ROBOT_FILE_BYTES = 1024 * 1024

_KEYS: dict[str, set[str]] = {
    "robot": {"name", "urdf", "base_link", "sensor_link", "convention", "dh", "joint_limits_deg", "joint_names", "flange_xyz_mm", "flange_rpy_deg"},
    "sensor": {"xyz_mm", "rpy_deg"},
    "mounting": {"gravity"},
    "tool": {"mass_kg", "cog_mm", "tcp_mm", "cog_radius_mm"},
    "tolerances": {"length_mm", "angle_deg", "mounting_deg", "cog_mm", "mass_kg", "bias_force_N", "bias_torque_Nm", "parameters"},
    "workspace": {"joint_ranges_deg", "pool_size", "target_size", "min_height_mm"},
    "motion": {"speed_deg_per_s", "speed_mm_per_s"},
}
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


class _File:
    """A parsed robot file with typed, located getters."""

    def __init__(self, path: Path, data: dict[str, Any]) -> None:
        self.path = path
        self.data = data

    def fail(self, key: str, message: str) -> InputError:
        return InputError(f"{self.path.name}: {key}: {message}")

    def get(self, section: str, key: str, default: Any = None) -> Any:
        return self.data.get(section, {}).get(key, default)

    def number(self, section: str, key: str, default: float | None = None, positive: bool = False) -> float:
        value = self.get(section, key, default)
        if value is None:
            raise self.fail(f"[{section}] {key}", "missing")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"[{section}] {key}", f"must be a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(f"[{section}] {key}", f"must be positive, got {value!r}")
        return float(value)

    def vector(self, section: str, key: str, length: int, default: list[float] | None = None) -> np.ndarray:
        value = self.get(section, key, default)
        if value is None:
            raise self.fail(f"[{section}] {key}", "missing")
        return self.check_vector(value, f"[{section}] {key}", length)

    def check_vector(self, value: Any, where: str, length: int) -> np.ndarray:
        if not isinstance(value, list) or len(value) != length:
            raise self.fail(where, f"must be a list of {length} numbers, got {value!r}"[:160])
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            raise self.fail(where, f"must hold finite numbers, got {value!r}"[:160])
        return np.array(value, dtype=float)

    def table(self, section: str, key: str, width: int, rows: int | None = None) -> np.ndarray:
        value = self.get(section, key)
        where = f"[{section}] {key}"
        if not isinstance(value, list) or not value:
            raise self.fail(where, "must be a non-empty list of rows")
        if rows is not None and len(value) != rows:
            raise self.fail(where, f"must have {rows} rows (one per joint), got {len(value)}")
        return np.array([self.check_vector(row, f"{where} row {k + 1}", width) for k, row in enumerate(value)])


def _read(path: Path) -> _File:
    try:
        if not path.is_file():
            raise InputError(f"{path}: no such robot file (built-in robots: medrue, ur5e, panda)")
        if path.stat().st_size > MAX_ROBOT_FILE_BYTES:
            raise InputError(f"{path.name}: robot file larger than {MAX_ROBOT_FILE_BYTES} bytes")
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path.name}: cannot read robot file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise InputError(f"{path.name}: not a TOML robot file: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    robot_file = _File(path, data)
    for section, value in data.items():
        if section not in _KEYS:
            raise robot_file.fail(f"[{section}]", f"unknown section (known: {', '.join(_KEYS)})")
        if not isinstance(value, dict):
            raise robot_file.fail(section, "must be a [table]")
        unknown = sorted(set(value) - _KEYS[section])
        if unknown:
            raise robot_file.fail(f"[{section}]", f"unknown key(s): {', '.join(unknown)}")
    if "robot" not in data:
        raise robot_file.fail("[robot]", "missing")
    return robot_file


def _name(f: _File, section: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise f.fail(f"[{section}] {key}", f"must be a name of letters, digits, '_', '.', '-', got {value!r}"[:160])
    return value


def _chain(f: _File) -> tuple[Chain, JointSpec]:
    robot = f.data["robot"]
    if ("urdf" in robot) == ("dh" in robot):
        raise f.fail("[robot]", "give either urdf = \"file.urdf\" or a DH table (convention, dh)")
    if "urdf" in robot:
        stray = sorted({"convention", "dh", "joint_limits_deg", "joint_names", "flange_xyz_mm", "flange_rpy_deg"} & set(robot))
        if stray:
            raise f.fail("[robot]", f"{', '.join(stray)} belong to DH robots, not to a URDF one")
        urdf = robot["urdf"]
        if not isinstance(urdf, str) or not urdf:
            raise f.fail("[robot] urdf", "must be a file name")
        sensor_link = robot.get("sensor_link")
        if not isinstance(sensor_link, str) or not sensor_link:
            raise f.fail("[robot] sensor_link", "missing: the link whose frame the sensor measures in")
        base_link = robot.get("base_link")
        if base_link is not None and not isinstance(base_link, str):
            raise f.fail("[robot] base_link", "must be a link name")
        urdf_path = _urdf_path(f.path, urdf)
        chain = chain_from_urdf(urdf_path, base_link, sensor_link, name_for_errors=f"{f.path.name}: {urdf_path.name}")
        names = tuple(_name(f, "robot", "urdf joint name", j.name) for j in chain.joints)
        kinds = tuple(j.kind for j in chain.joints)
        return chain, JointSpec(names, kinds)
    convention = robot.get("convention")
    if convention not in ("dh", "mdh"):
        raise f.fail("[robot] convention", f"must be \"dh\" or \"mdh\", got {convention!r}")
    for key in ("base_link", "sensor_link"):
        if key in robot:
            raise f.fail(f"[robot] {key}", "belongs to URDF robots; a DH robot's sensor frame is given in [sensor] from the flange")
    table = f.table("robot", "dh", 4)
    n = table.shape[0]
    rows = [(a * _DEG, l * _MM, th * _DEG, d * _MM) for a, l, th, d in table]
    limits = None
    if "joint_limits_deg" in robot:
        lim = f.table("robot", "joint_limits_deg", 2, rows=n)
        if np.any(lim[:, 0] >= lim[:, 1]):
            raise f.fail("[robot] joint_limits_deg", "each row must be [lo, hi] with lo < hi")
        limits = [(lo * _DEG, hi * _DEG) for lo, hi in lim]
    flange = None
    if "flange_xyz_mm" in robot or "flange_rpy_deg" in robot:
        xyz = f.vector("robot", "flange_xyz_mm", 3, [0.0, 0.0, 0.0]) * _MM
        rpy = f.vector("robot", "flange_rpy_deg", 3, [0.0, 0.0, 0.0]) * _DEG
        flange = FixedTransform(rpy_matrix(*rpy), xyz)
    message_names = None
    if "joint_names" in robot:
        given = robot["joint_names"]
        if not isinstance(given, list) or len(given) != n:
            raise f.fail("[robot] joint_names", f"must list {n} names, one per DH row")
        message_names = tuple(_name(f, "robot", "joint_names", v) for v in given)
        if len(set(message_names)) != n:
            raise f.fail("[robot] joint_names", "names must be distinct")
    chain = dh_chain(rows, convention, limits, flange)
    return chain, JointSpec(tuple(j.name for j in chain.joints), ("angle",) * n, message_names)


def default_joint_range(kind: str, lower: float, upper: float) -> tuple[float, float]:
    """The sampling range of a joint with limits ``[lower, upper]`` (rad or m) when the robot file gives none.

    A revolute joint that can turn a full revolution or more samples one turn
    only (the same orientations, shorter moves): the turn ``[a, a + 2π]`` inside
    the limits that starts closest to ``-π``, i.e. ``[-π, π]`` whenever the limits
    allow it.  Any other range is the limits themselves: ``[47°, 313°]`` stays
    ``[47°, 313°]``.
    """
    if kind != "angle" or upper - lower < 2.0 * math.pi:
        return lower, upper
    start = min(max(-math.pi, lower), upper - 2.0 * math.pi)
    return start, start + 2.0 * math.pi


def _workspace(f: _File, chain: Chain, joints: JointSpec) -> JointBoxWorkspace:
    ranges = [default_joint_range(j.kind, j.lower, j.upper) for j in chain.joints]
    lower, upper = np.array([r[0] for r in ranges]), np.array([r[1] for r in ranges])
    locked = [j.name for j in chain.joints if j.lower == j.upper]
    if locked:
        raise f.fail("[robot] urdf", f"joint(s) {', '.join(locked)}: lower = upper limit (a locked joint): make it a fixed joint")
    if "joint_ranges_deg" in f.data.get("workspace", {}):
        box = f.table("workspace", "joint_ranges_deg", 2, rows=len(joints))
        factor = joints.to_si
        lower, upper = box[:, 0] * factor, box[:, 1] * factor
        outside = [joints.columns[k] for k in range(len(joints)) if lower[k] < chain.joints[k].lower - 1e-12 or upper[k] > chain.joints[k].upper + 1e-12]
        if outside:
            raise f.fail("[workspace] joint_ranges_deg", f"outside the joint limits for {', '.join(outside)}")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise f.fail("[workspace] joint_ranges_deg", "needed: a prismatic joint without limits has no sampling range")
    if np.any(lower >= upper):
        raise f.fail("[workspace] joint_ranges_deg", "each range must be [lo, hi] with lo < hi")

    def count(key: str, default: int) -> int:
        value = f.get("workspace", key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1_000_000:
            raise f.fail(f"[workspace] {key}", f"must be an integer in 1 … 1000000, got {value!r}")
        return value

    return JointBoxWorkspace(
        lower, upper, count("pool_size", 40000), count("target_size", 1000), f.number("workspace", "min_height_mm", 50.0) * _MM
    )


def _tolerances(f: _File) -> Tolerances:
    """``[tolerances]`` and ``[tool] cog_radius_mm`` (defaults: :class:`~wrenchcal.priors.Tolerances`)."""
    default = Tolerances()

    def sigma(key: str, factor: float, fallback: float) -> float:
        return f.number("tolerances", key, fallback / factor, positive=True) * factor

    return Tolerances(
        length=sigma("length_mm", _MM, default.length),
        angle=sigma("angle_deg", _DEG, default.angle),
        mounting_angle=sigma("mounting_deg", _DEG, default.mounting_angle or default.angle),
        cog=sigma("cog_mm", _MM, default.cog),
        mass=sigma("mass_kg", 1.0, default.mass),
        bias_force=sigma("bias_force_N", 1.0, default.bias_force),
        bias_torque=sigma("bias_torque_Nm", 1.0, default.bias_torque),
        cog_radius=f.number("tool", "cog_radius_mm", default.cog_radius / _MM, positive=True) * _MM,
    )


def _tolerance_overrides(f: _File, spec: ParameterSpec) -> dict[str, float]:
    """``[tolerances.parameters]``: file key → σ in its unit, as parameter name → σ SI."""
    table = f.get("tolerances", "parameters", {})
    if not isinstance(table, dict):
        raise f.fail("[tolerances] parameters", "must be a table of file key = tolerance")
    keys = dict(zip(spec.file_keys, range(len(spec))))
    out: dict[str, float] = {}
    for key in table:
        if key not in keys:
            raise f.fail(f"[tolerances.parameters] {key}", f"no such parameter of this robot (e.g. {spec.file_keys[0]})")
        j = keys[key]
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise f.fail(f"[tolerances.parameters] {key}", f"must be a positive number, got {value!r}")
        out[spec.names[j]] = float(value) * float(spec.si_to_file_factor()[j]) ** -1
    return out


def referenced_files(path: str | os.PathLike[str]) -> list[Path]:
    """The files a robot file names (its URDF), as paths; empty when ``path`` is not a readable robot file.

    For the commands' input checks: an output folder that holds a robot's URDF
    would delete it. Errors are left to :func:`load_robot_file`.
    """
    import tomllib

    try:
        with open(path, "rb") as stream:
            urdf = tomllib.load(stream).get("robot", {}).get("urdf")
    except (OSError, ValueError, AttributeError):
        return []
    if not isinstance(urdf, str) or not urdf:
        return []
    return [_urdf_path(Path(path), urdf)]


def _urdf_path(robot_file: Path, urdf: str) -> Path:
    """The URDF a robot file names: ``urdf`` as given when absolute, else relative to the robot file's folder."""
    return Path(urdf) if os.path.isabs(urdf) else robot_file.parent / urdf


def load_robot_file(path: str | os.PathLike[str], name: str | None = None) -> SerialArm:
    """A :class:`SerialArm` from a robot file.

    Parameters
    ----------
    path : path-like
        The TOML file; a URDF it names is read relative to it.
    name : str, optional
        Name to give the robot instead of ``[robot] name``.

    Raises
    ------
    InputError
        One line naming the file and the key for anything wrong in it or in its URDF.
    """
    f = _read(Path(path))
    robot_name = _name(f, "robot", "name", f.get("robot", "name", Path(path).stem)) if name is None else name
    chain, joints = _chain(f)
    sensor_t = f.vector("sensor", "xyz_mm", 3, [0.0, 0.0, 0.0]) * _MM
    rpy = f.vector("sensor", "rpy_deg", 3, [0.0, 0.0, 0.0]) * _DEG
    sensor_r = rpy_matrix(*rpy)
    alpha_s, beta_s, gamma_s = (float(v) for v in euler_xyz_angles(sensor_r))
    if not np.allclose(euler_xyz(alpha_s, beta_s, gamma_s), sensor_r, atol=1e-12):
        raise f.fail("[sensor] rpy_deg", "a sensor pitched by exactly ±90° about y cannot be written in wrenchcal's angles; tilt it by 1e-6°")
    gravity = f.vector("mounting", "gravity", 3, [0.0, 0.0, -1.0])
    try:
        beta0, gamma0 = gravity_direction_angles(gravity)
    except ValueError:
        raise f.fail("[mounting] gravity", f"must be a non-zero direction, got {gravity.tolist()}") from None
    mass = f.number("tool", "mass_kg", positive=True)
    cog = f.vector("tool", "cog_mm", 3, [0.0, 0.0, 0.0]) * _MM
    tcp = f.vector("tool", "tcp_mm", 3, [0.0, 0.0, 0.0]) * _MM
    tolerances = _tolerances(f)
    cog_flange = sensor_t + sensor_r @ cog
    core_nominal = {
        "alpha0": 0.0, "beta0": beta0, "gamma0": gamma0,
        "xS": sensor_t[0], "yS": sensor_t[1], "zS": sensor_t[2], "alphaS": alpha_s, "betaS": beta_s, "gammaS": gamma_s,
        "xG": cog_flange[0], "yG": cog_flange[1], "zG": cog_flange[2], "m": mass,
    }
    speeds = np.array([
        f.number("motion", "speed_deg_per_s", 60.0, positive=True) * _DEG if j.kind == "angle" else f.number("motion", "speed_mm_per_s", 100.0, positive=True) * _MM
        for j in chain.joints
    ])
    workspace = _workspace(f, chain, joints)
    try:
        robot = SerialArm(robot_name, chain, joints, core_nominal, tcp, workspace, speeds, description=str(path))
    except ValueError as exc:  # e.g. a URDF joint whose error-parameter names collide
        raise InputError(f"{f.path.name}: {exc}") from None
    robot.tolerances = dataclasses.replace(tolerances, overrides=_tolerance_overrides(f, robot.params))  # its errors name the file already
    return robot
