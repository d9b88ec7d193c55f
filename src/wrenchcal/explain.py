"""Why the gravity wrench cannot see a parameter: a physical reason for each elimination.

The identifiability analysis (:mod:`wrenchcal.identifiability`) says *that* a
parameter is eliminated (a zero column, or a column the kept ones reproduce);
this module says *why*, from the model itself, never from a list of names:

* a zero column of a **length** parameter — it moves the tool without turning
  it: gravity sees orientation only;
* a zero column of an **angle** parameter that turns the tool about the vertical
  in every pose — a rotation about gravity (heading) leaves gravity where it is;
* a zero column of a parameter that does not move the sensor at all — it lies
  beyond the sensor (the tool frame), off the load path;
* a **redundant** angle that turns the tool about the same axis as a kept angle
  in every pose — the two offsets show only as their sum (parallel joint axes,
  or a sensor rotation about the last joint's axis, which is that joint's offset);
* a redundant parameter whose effect is reproduced by the centre-of-gravity
  columns — the lever arm is seen only as ``p_G − p_S``;
* otherwise, the kept parameters its effect is a combination of.

Directions are measured on the model's tool orientation: a central difference of
``R(p ± h e_k)`` gives the angular velocity ``ω_k`` (base/world frame) of every pose.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from wrenchcal.identifiability import REASON_NO_EFFECT, IdentifiabilityResult
from wrenchcal.robots.base import GravityRobot, Robot
from wrenchcal.robots.core import CENTRE_OF_GRAVITY, MOUNTING_ROTATION, GravityCore
from wrenchcal.scaling import column_scale

Array = NDArray[np.float64]

#: Step of the central differences, SI (rad or m).
STEP = 1e-6
#: Relative size below which an effect counts as absent.
ABSENT = 1e-7
#: Cosine above which two rotation axes are the same in a pose.
SAME_AXIS = 1.0 - 1e-9


def _angular_velocities(robot: Robot, q: Array, p: Array, k: int) -> Array:
    """ω_k (N, 3): the tool's rotation per unit of parameter ``k``.

    Where orientations are reported in the base frame, a mounting angle turns
    gravity, not the tool; turning gravity by ω is turning the tool by −ω, so that
    is what is returned for it.
    """
    dp = np.zeros_like(p)
    dp[k] = STEP
    core = _core(robot)
    if robot.params.names[k] in MOUNTING_ROTATION and not core.layout.world_frame:
        m = core.frames(p + dp).r0.T @ core.frames(p - dp).r0  # ≈ I − 2h [ω_base]×, ω_base the mounting's turn in the base frame
        w = -np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / (4.0 * STEP)
        return np.broadcast_to(-w, (q.shape[0], 3)).copy()
    plus, minus = robot.forward(q, p + dp).rotation, robot.forward(q, p - dp).rotation
    assert plus is not None and minus is not None
    m = np.einsum("nij,nkj->nik", plus, minus)  # ≈ I + 2h [ω]×
    return np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=1) / (4.0 * STEP)


def _core(robot: Robot) -> GravityCore:
    """The robot's gravity-wrench core (every explained robot is a :class:`GravityRobot`)."""
    if not isinstance(robot, GravityRobot):
        raise TypeError(f"{robot.name}: not a robot on the gravity-wrench core")
    return robot.core


def _up(robot: Robot, p: Array) -> Array:
    """The vertical (against gravity) in the frame of the robot's reported orientations."""
    core = _core(robot)
    frames = core.frames(p)
    up = -frames.gravity_world if core.layout.world_frame else -frames.gravity_base
    return up / np.linalg.norm(up)


#: Configurations the reasons are computed on (evenly spaced over those given): a few hundred suffice.
CONFIGURATIONS = 300


def explain_eliminated(
    robot: Robot, q: Array, ident: IdentifiabilityResult, names: tuple[str, ...], configurations: int = CONFIGURATIONS
) -> dict[str, str]:
    """A one-line physical reason for every parameter ``ident`` eliminates.

    Parameters
    ----------
    robot : Robot
        A robot on the generic core (its forward model reports orientations).
    q : ndarray, shape (N, n_joints)
        Configurations the analysis ran on, SI.
    ident : IdentifiabilityResult
        The analysis, with indices into ``names``.
    names : tuple of str
        The analysed columns: the robot's parameters, then optionally the six
        sensor biases (additive, identity columns of the wrench).
    configurations : int
        The reasons are computed on this many configurations of ``q``, evenly spaced.

    Returns
    -------
    dict of str to str
        Eliminated parameter name → reason.
    """
    n_params = len(robot.params)
    if len(names) not in (n_params, n_params + 6):
        raise ValueError(f"names must be the robot's {n_params} parameters, optionally followed by 6 biases, got {len(names)}")
    q = q[np.linspace(0, len(q) - 1, min(configurations, len(q))).astype(int)]
    d_wrench = robot.wrench_jacobians(q)[1]  # (N, 6, P) at nominal
    if len(names) > n_params:
        d_wrench = np.concatenate([d_wrench, np.broadcast_to(np.eye(6), (len(q), 6, 6))], axis=2)
    jacobian = d_wrench.reshape(-1, len(names))
    p = robot.params.nominal.copy()
    up = _up(robot, p)
    scale = column_scale(jacobian, zero_atol=0.0).scale  # Eq. 27; exactly-zero columns keep 1
    kept = list(ident.identifiable)
    omega: dict[int, Array] = {}

    def turn(k: int) -> Array:
        if k not in omega:
            omega[k] = _angular_velocities(robot, q, p, k)
        return omega[k]

    cog = {robot.params.index[c] for c in CENTRE_OF_GRAVITY if c in robot.params.index}
    out: dict[str, str] = {}
    d_position: Array | None = None
    kept_qr: tuple[Array, Array] | None = None
    for e in ident.eliminated:
        k = e.index
        name = names[k]
        if k >= n_params:
            out[name] = "an extra column with no effect here" if e.reason == REASON_NO_EFFECT else "a combination of other columns"
            continue
        kind = robot.params.kinds[k]
        w = turn(k)
        w_norm = np.linalg.norm(w, axis=1)
        turns = float(np.max(w_norm)) > ABSENT
        if e.reason == REASON_NO_EFFECT:
            if not turns:
                if d_position is None:
                    d_position = robot.jacobians(q[:20], p).d_position
                moves = float(np.max(np.abs(d_position[:, :, k]))) > ABSENT
                if kind == "length" or moves:
                    out[name] = "a translation: it moves the tool without turning it, and gravity sees orientation only"
                else:
                    out[name] = "no effect on the model at all"
            elif float(np.max(np.linalg.norm(np.cross(w, up), axis=1))) <= ABSENT * max(1.0, float(np.max(w_norm))):
                out[name] = "a rotation about the vertical (heading about gravity): it leaves gravity where it is in the sensor frame"
            else:
                out[name] = "turns the tool but not the sensor (beyond the sensor, off the load path)"
            continue
        # redundant: which kept columns reproduce it
        if kept_qr is None:  # one factorisation for every redundant column
            kept_qr = np.linalg.qr(jacobian[:, kept] / scale[kept])
        q_factor, r_factor = kept_qr
        coef = np.linalg.lstsq(r_factor, q_factor.T @ (jacobian[:, k] / scale[k]), rcond=None)[0]
        order = np.argsort(-np.abs(coef))
        partners = [kept[j] for j in order if abs(coef[j]) > 1e-3][:4]
        partner_names = [names[j] for j in partners]
        if turns and kind == "angle":
            same = [
                names[j] for j in partners
                if j < n_params and robot.params.kinds[j] == "angle" and _same_axis(w, turn(j))
            ]
            if same:
                out[name] = f"turns the tool about the same axis as {same[0]} in every pose: only their sum is seen"
                continue
        if partners and set(partners) <= cog | set(range(n_params, len(names))) and set(partners) & cog:
            out[name] = "the lever arm: the wrench sees the sensor position and the centre of gravity only as p_G − p_S"
            continue
        out[name] = f"only in combination with {', '.join(partner_names) or 'the kept parameters'}: their effects on the wrench are linearly dependent in every pose"
    return out


def _same_axis(a: Array, b: Array) -> bool:
    """True where two angular-velocity fields (N, 3) are (anti-)parallel in every pose."""
    na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    if np.any(na <= ABSENT) or np.any(nb <= ABSENT):
        return False
    cos = np.abs(np.einsum("ni,ni->n", a, b)) / (na * nb)
    return bool(np.all(cos >= SAME_AXIS))
