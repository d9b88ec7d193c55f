"""The tool on the sensor: its orientation's derivative with respect to the parameters (serial arms), and its centre of gravity in the sensor frame.

Light on purpose (numpy and the robot core only): calibrate, the verdict, the
sizing and the task-oriented design index ``I_orient`` need them without
importing the studies.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from wrenchcal.robots.base import GravityRobot, Robot
from wrenchcal.robots.core import CENTRE_OF_GRAVITY, SENSOR_POSITION, SENSOR_ROTATION
from wrenchcal.rotations import euler_xyz, euler_xyz_with_derivatives

Array = NDArray[np.float64]


def tool_angular_jacobian(robot: GravityRobot, q: Array, p: Array) -> Array:
    """``ω`` (N, 3, P) with ``∂R_tool/∂p_k = [ω_k]× R_tool`` (base frame): the tool-rotation derivative.

    Kinematic parameters turn the flange (their twist), the sensor-rotation
    angles turn the sensor on it; nothing else turns the tool of an arm (the
    mounting only turns gravity).
    """
    if robot.core.layout.world_frame or robot.core.layout.tool_frame:
        raise ValueError("tool_angular_jacobian: only for arms (orientations in the base frame, fixed tool centre)")
    q = robot.check_joints(q)
    p = robot.check_params(p)
    flange = robot.flange(q, p[: robot.n_kinematic], jacobian=True)
    assert flange.omega is not None
    out = np.zeros((q.shape[0], 3, len(robot.params)))
    out[:, :, : robot.n_kinematic] = flange.omega.transpose(2, 1, 0)
    index = robot.params.index
    angles = [p[index[name]] for name in SENSOR_ROTATION]
    rs, da, db, dg = euler_xyz_with_derivatives(*angles)
    for name, dr in zip(SENSOR_ROTATION, (da, db, dg)):
        m = dr @ rs.T
        local = 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
        out[:, :, index[name]] = flange.rotation @ local
    return out


def cog_in_sensor_frame(robot: Robot, p: Array) -> Array:
    """The tool's centre of gravity in the sensor frame, ``R_Sᵀ (p_G − p_S)``, m, (3,)."""
    index = robot.params.index
    rs = euler_xyz(*(p[index[name]] for name in SENSOR_ROTATION))
    lever = np.array([p[index[g]] - p[index[s]] for g, s in zip(CENTRE_OF_GRAVITY, SENSOR_POSITION)])
    return rs.T @ lever
