"""Serial kinematic chains: elementary motions, evaluated batched, with exact Jacobians.

A chain is a sequence of *steps* from the robot's base frame to its flange (the
frame of the link that carries the sensor):

* :class:`FixedTransform` — a constant frame change (a URDF joint origin, a fixed
  joint, a flange offset);
* :class:`Motion` — a rotation about, or a translation along, a unit axis of the
  current frame by ``offset + q[joint] + p[parameter]`` (either of ``joint`` and
  ``parameter`` may be absent).

A DH row ``Rz(θ + q) Tz(d) Tx(a) Rx(α)`` is four motions; a URDF joint is its
origin, six error motions (three translations, three rotations, all zero at
nominal) and the joint's own motion. Every kinematic error parameter is one
motion's ``parameter``; so is nothing else.

**Jacobian.** A motion about unit axis ``a`` (base frame) through the point ``o``
(base frame) perturbs the flange pose ``(R, t)`` by ``dR = [a]× R ds`` and
``dt = a × (t − o) ds``; a translation along ``a`` by ``dR = 0``, ``dt = a ds``.
The chain's Jacobian is therefore returned in this *twist* form: for every
parameter ``k`` an angular part ``ω_k`` and a linear part ``v_k``, both in the base
frame, with ``∂R/∂p_k = [ω_k]× R`` and ``∂t/∂p_k = v_k``. It is exact at every
``p``, not only at nominal (each motion's axis is taken in the frame it acts in).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
from numpy.typing import NDArray

from wrenchcal.params import Parameter

Array = NDArray[np.float64]

MotionKind = Literal["rotation", "translation"]


@dataclass(frozen=True)
class FixedTransform:
    """A constant frame change ``[[rotation, translation], [0, 1]]``.

    Attributes
    ----------
    rotation : ndarray, shape (3, 3)
    translation : ndarray, shape (3,)
        m.
    """

    rotation: Array
    translation: Array


@dataclass(frozen=True)
class Motion:
    """A rotation about (rad) or translation along (m) a unit axis of the current frame.

    The amount is ``offset + q[:, joint] + p[parameter]``, the last two only where
    ``joint`` / ``parameter`` are not None.

    Attributes
    ----------
    kind : {"rotation", "translation"}
    axis : tuple of 3 floats
        Unit vector in the current frame.
    offset : float
        Constant part, rad or m.
    joint : int or None
        Index of the joint variable that adds to the amount.
    parameter : int or None
        Index of the chain parameter that adds to the amount.
    """

    kind: MotionKind
    axis: tuple[float, float, float]
    offset: float = 0.0
    joint: int | None = None
    parameter: int | None = None


Step = FixedTransform | Motion


@dataclass(frozen=True)
class ChainJoint:
    """An actuated joint of a chain.

    Attributes
    ----------
    name : str
        Joint name, e.g. ``"shoulder_pan_joint"`` or ``"q1"``.
    kind : {"angle", "length"}
        Revolute (rad) or prismatic (m).
    lower, upper : float
        Joint limits, SI; ``-inf, inf`` for a continuous joint.
    """

    name: str
    kind: Literal["angle", "length"]
    lower: float = -math.inf
    upper: float = math.inf


@dataclass(frozen=True)
class Chain:
    """A serial chain from the base frame to the flange.

    Attributes
    ----------
    steps : tuple of FixedTransform or Motion
    joints : tuple of ChainJoint
        The actuated joints, in the order of the columns of ``q``.
    parameters : tuple of Parameter
        The kinematic error parameters, in the order of ``p``; each is the
        ``parameter`` of exactly one motion.
    """

    steps: tuple[Step, ...]
    joints: tuple[ChainJoint, ...]
    parameters: tuple[Parameter, ...]

    def __post_init__(self) -> None:
        used = [s.parameter for s in self.steps if isinstance(s, Motion) and s.parameter is not None]
        if sorted(used) != list(range(len(self.parameters))):
            raise ValueError("every chain parameter must drive exactly one motion")
        moved = {s.joint for s in self.steps if isinstance(s, Motion) and s.joint is not None}
        if moved != set(range(len(self.joints))):
            raise ValueError("every joint of a chain must drive a motion")
        for s in self.steps:
            if isinstance(s, Motion) and not math.isclose(float(np.linalg.norm(s.axis)), 1.0, rel_tol=0.0, abs_tol=1e-12):
                raise ValueError(f"motion axis {s.axis} is not a unit vector")


@dataclass(frozen=True)
class ChainPose:
    """Flange poses of a chain, optionally with the twist-form Jacobian.

    Attributes
    ----------
    rotation : ndarray, shape (N, 3, 3)
        Flange orientation in the base frame.
    translation : ndarray, shape (N, 3)
        Flange origin in the base frame, m.
    omega : ndarray, shape (N, 3, K) or None
        Angular part of ``∂/∂p_k``: ``∂R/∂p_k = [ω_k]× R``; rad⁻¹·rad = 1 per rad
        (or per m for a translation parameter, where it is zero).
    velocity : ndarray, shape (N, 3, K) or None
        ``∂t/∂p_k``, m per SI unit of ``p_k``.
    joint_origins : ndarray, shape (N, n_joints, 3) or None
        Origin of the frame each joint moves, in the base frame, m.
    """

    rotation: Array
    translation: Array
    omega: Array | None = None
    velocity: Array | None = None
    joint_origins: Array | None = None


def axis_rotation(axis: Sequence[float] | Array, angle: float | Array) -> Array:
    """Rotation by ``angle`` (rad, scalar or (N,)) about the unit ``axis`` (Rodrigues).

    Returns shape (3, 3) for a scalar angle, (N, 3, 3) for an array.
    """
    u = np.asarray(axis, dtype=float)
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    uu = np.outer(u, u)
    theta = np.asarray(angle, dtype=float)
    c, s = np.cos(theta)[..., None, None], np.sin(theta)[..., None, None]
    return c * np.eye(3) + s * k + (1.0 - c) * uu


def _check(chain: Chain, q: Array, p: Array) -> tuple[Array, Array]:
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != len(chain.joints):
        raise ValueError(f"q must have shape (N, {len(chain.joints)}), got {q.shape}")
    p = np.asarray(p, dtype=float)
    if p.shape != (len(chain.parameters),):
        raise ValueError(f"chain parameters must have shape ({len(chain.parameters)},), got {p.shape}")
    return q, p


def evaluate_chain(chain: Chain, q: Array, p: Array, jacobian: bool = False) -> ChainPose:
    """Flange poses for joints ``q`` (N, n_joints) at chain parameters ``p`` (K,), SI.

    Constant steps between two joint motions are composed once (3×3 work); the
    batched work is done component-major, on rotations stored ``(3, 3, N)`` and
    points ``(3, N)``, so that every operation runs on contiguous ``(N,)`` rows:
    a joint about a coordinate axis mixes two columns, a constant step is one
    small matrix product.

    Parameters
    ----------
    chain : Chain
    q : ndarray, shape (N, n_joints)
        Joints, rad or m.
    p : ndarray, shape (K,)
        Error parameters, rad or m.
    jacobian : bool
        Also return ``omega`` and ``velocity`` (N, 3, K), views of
        parameter-major ``(K, 3, N)`` arrays.
    """
    q, p = _check(chain, q, p)
    n = q.shape[0]
    # run: the batched frame at the last joint motion; pending: constant steps since
    run_r: Array = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, n))
    run_t: Array = np.zeros((3, n))
    pend_r, pend_t = np.eye(3), np.zeros(3)
    records: list[tuple[int, MotionKind, Array, Array]] = []  # parameter, kind, axis (3, N), origin (3, N)
    origins: list[Array] = [run_t] * len(chain.joints)
    for step in chain.steps:
        if isinstance(step, FixedTransform):
            pend_t = pend_t + pend_r @ step.translation
            pend_r = pend_r @ step.rotation
            continue
        axis = np.asarray(step.axis, dtype=float)
        if jacobian and step.parameter is not None:
            origin = run_t + _apply(run_r, pend_t) if step.kind == "rotation" else run_t  # a translation's origin is unused
            records.append((step.parameter, step.kind, _apply(run_r, pend_r @ axis), origin))
        amount = step.offset + (p[step.parameter] if step.parameter is not None else 0.0)
        if step.joint is None:
            if step.kind == "rotation":
                pend_r = pend_r @ axis_rotation(axis, amount)
            else:
                pend_t = pend_t + pend_r @ (axis * amount)
            continue
        run_t = run_t + _apply(run_r, pend_t)
        run_r = _compose_constant(run_r, pend_r)
        pend_r, pend_t = np.eye(3), np.zeros(3)
        origins[step.joint] = run_t
        values = amount + q[:, step.joint]
        if step.kind == "rotation":
            run_r = _rotate(run_r, axis, values)
        else:
            run_t = run_t + _apply(run_r, axis) * values
    rotation_cm = _compose_constant(run_r, pend_r)
    translation_cm = run_t + _apply(run_r, pend_t)
    rotation = np.ascontiguousarray(rotation_cm.transpose(2, 0, 1))
    translation = np.ascontiguousarray(translation_cm.T)
    joint_origins = np.stack(origins, axis=0).transpose(2, 0, 1)
    if not jacobian:
        return ChainPose(rotation, translation, joint_origins=joint_origins)
    k = len(chain.parameters)
    # parameter-major storage (K, 3, N): what the gravity core consumes
    omega = np.zeros((k, 3, n))
    velocity = np.zeros((k, 3, n))
    for index, kind, axis_base, origin in records:
        if kind == "rotation":
            omega[index] = axis_base
            velocity[index] = _cross(axis_base, translation_cm - origin)
        else:
            velocity[index] = axis_base
    return ChainPose(rotation, translation, omega.transpose(2, 1, 0), velocity.transpose(2, 1, 0), joint_origins)


def _apply(rotations: Array, vector: Array) -> Array:
    """``R_n v`` for rotations (3, 3, N) and one vector (3,): (3, N)."""
    return rotations[:, 0] * vector[0] + rotations[:, 1] * vector[1] + rotations[:, 2] * vector[2]


def _compose_constant(rotations: Array, constant: Array) -> Array:
    """``R_n C`` for rotations (3, 3, N) and one matrix (3, 3): row ``i`` is ``Cᵀ R[i]``."""
    return np.matmul(constant.T, rotations)


#: For a rotation about coordinate axis k: the two columns it mixes, ``(a, b)`` with
#: ``R Rk(θ)``: col_a ← c col_a + s col_b, col_b ← c col_b − s col_a.
_MIXED_COLUMNS = {0: (1, 2), 1: (2, 0), 2: (0, 1)}


def _rotate(rotations: Array, axis: Array, angles: Array) -> Array:
    """``R_n Rot(axis, θ_n)`` for rotations (3, 3, N), a unit axis (3,) and angles (N,).

    About a coordinate axis (the usual case: DH z and x, most URDF axes) only two
    columns change; any other axis goes through Rodrigues.
    """
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) > 1e-15:
        turn = axis_rotation(axis, angles).transpose(1, 2, 0)  # (3, 3, N)
        return np.einsum("ijn,jkn->ikn", rotations, turn)
    theta = angles if axis[k] > 0 else -angles
    c, s = np.cos(theta), np.sin(theta)
    a, b = _MIXED_COLUMNS[k]
    out = np.array(rotations)
    col_a, col_b = rotations[:, a], rotations[:, b]
    out[:, a] = c * col_a + s * col_b
    out[:, b] = c * col_b - s * col_a
    return out


def _cross(a: Array, b: Array) -> Array:
    """Cross product of two (3, N) arrays, column by column."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def joint_limits(chain: Chain) -> tuple[Array, Array]:
    """Lower and upper joint limits (n_joints,), SI; ±inf where unlimited."""
    return np.array([j.lower for j in chain.joints]), np.array([j.upper for j in chain.joints])


# -- DH tables ------------------------------------------------------------------

#: Consecutive joint axes closer than this to parallel get a Hayati rotation β
#: (about y), since a DH table cannot describe their small tilt in the plane of
#: the common normal well (Hayati & Mirmirani, 1985).
PARALLEL_TOLERANCE_DEG = 1.0

_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_MM = 1e-3
_DEG = math.pi / 180.0


def _parallel(alpha: float) -> bool:
    """True where a twist angle ``alpha`` (rad) makes two consecutive axes (anti-)parallel."""
    return abs(math.sin(alpha)) < math.sin(PARALLEL_TOLERANCE_DEG * _DEG) and abs(math.cos(alpha)) > 0.5


def dh_chain(
    rows: Sequence[Sequence[float]],
    convention: Literal["dh", "mdh"],
    limits: Sequence[tuple[float, float]] | None = None,
    flange: FixedTransform | None = None,
    joint_names: Sequence[str] | None = None,
) -> Chain:
    """A chain from a DH or modified-DH table of revolute joints.

    Parameters
    ----------
    rows : sequence of (alpha, a, theta_offset, d)
        One row per joint, SI (rad, m). Standard DH (``"dh"``):
        ``T_i = Rz(θ_i + q_i) Tz(d_i) Tx(a_i) Rx(α_i)``. Modified DH (``"mdh"``,
        Craig): ``T_i = Rx(α_{i−1}) Tx(a_{i−1}) Rz(θ_i + q_i) Tz(d_i)``, row ``i``
        holding ``α_{i−1}, a_{i−1}, θ_i, d_i``.
    convention : {"dh", "mdh"}
    limits : sequence of (lower, upper), optional
        Joint limits, rad; default unlimited.
    flange : FixedTransform, optional
        Constant transform from the last DH frame to the flange.
    joint_names : sequence of str, optional
        Default ``q1 … qn``.

    Returns
    -------
    Chain
        Error parameters per joint ``i``: ``dtheta{i}``, ``dd{i}``, ``da{i}``,
        ``dalpha{i}``, and ``beta{i}`` (a Hayati rotation about y after the twist)
        where joint ``i``'s axis and the next joint's are within
        :data:`PARALLEL_TOLERANCE_DEG` of parallel.
    """
    if convention not in ("dh", "mdh"):
        raise ValueError(f"DH convention must be 'dh' or 'mdh', got {convention!r}")
    n = len(rows)
    names = list(joint_names) if joint_names is not None else [f"q{i + 1}" for i in range(n)]
    limits = list(limits) if limits is not None else [(-math.inf, math.inf)] * n
    if len(names) != n or len(limits) != n:
        raise ValueError("DH table, joint names and joint limits must have one entry per joint")
    params: list[Parameter] = []
    steps: list[Step] = []

    def param(name: str, kind: Literal["angle", "length"], group: str) -> int:
        params.append(Parameter(name, group, kind, 0.0))
        return len(params) - 1

    for i, row in enumerate(rows):
        if len(row) != 4:
            raise ValueError(f"DH row {i + 1} must have 4 entries (alpha, a, theta_offset, d), got {len(row)}")
        alpha, a, theta, d = (float(v) for v in row)
        group = f"joint {i + 1}"
        twist_parallel = _parallel(alpha) and (i + 1 < n if convention == "dh" else i > 0)
        rz = Motion("rotation", _Z, theta, joint=i, parameter=param(f"dtheta{i + 1}", "angle", group))
        tz = Motion("translation", _Z, d, parameter=param(f"dd{i + 1}", "length", group))
        tx = Motion("translation", _X, a, parameter=param(f"da{i + 1}", "length", group))
        rx = Motion("rotation", _X, alpha, parameter=param(f"dalpha{i + 1}", "angle", group))
        beta = [Motion("rotation", _Y, 0.0, parameter=param(f"beta{i + 1}", "angle", group))] if twist_parallel else []
        steps += [rz, tz, tx, rx, *beta] if convention == "dh" else [rx, tx, *beta, rz, tz]
    if flange is not None:
        steps.append(flange)
    joints = tuple(ChainJoint(name, "angle", float(lo), float(hi)) for name, (lo, hi) in zip(names, limits))
    return Chain(tuple(steps), joints, tuple(params))
