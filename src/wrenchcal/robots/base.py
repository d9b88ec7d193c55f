"""The interface every robot model implements.

A robot is a parameter registry (:class:`~wrenchcal.params.ParameterSpec`), a joint
registry (:class:`JointSpec`) and two batched functions: :meth:`Robot.forward`
(tool position in the world frame and gravity wrench in the sensor frame) and
:meth:`Robot.jacobians` (the same plus their derivatives with respect to every
parameter). Everything is SI inside: joints in m or rad, positions in m, forces in
N, torques in N·m.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from wrenchcal.params import FILE_UNIT, TO_SI, ParameterSpec
from wrenchcal.priors import Tolerances
from wrenchcal.robots.core import GravityCore

if TYPE_CHECKING:
    from wrenchcal.workspace import WorkspaceSampler

Array = NDArray[np.float64]

#: Column names of the six wrench components in files, in the order of ``(N, 6)`` arrays.
WRENCH_COLUMNS: tuple[str, ...] = ("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm")

#: Column names of the tool-centre position in files (base frame of a serial arm, world frame of the MedRUE).
POSITION_COLUMNS: tuple[str, ...] = ("x_mm", "y_mm", "z_mm")

#: Column names of the tool orientation in files: a unit quaternion, scalar first (same frame as the position).
QUATERNION_COLUMNS: tuple[str, ...] = ("qw", "qx", "qy", "qz")


@dataclass(frozen=True)
class JointSpec:
    """Names and kinds of a robot's joints.

    Attributes
    ----------
    names : tuple of str
        Joint names in the order of the columns of ``(N, n_joints)`` arrays.
    kinds : tuple of {"length", "angle"}
        ``"length"`` for prismatic joints (m inside, mm in files), ``"angle"`` for
        revolute joints (rad inside, deg in files).
    source_names : tuple of str, optional
        The joints' names in the controller's messages (ROS ``JointState``), e.g.
        ``shoulder_pan_joint`` for joint ``q1`` of a DH-described UR5e.
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    #: Names of the joints in ``sensor_msgs/JointState`` messages and other logs of
    #: the robot's controller, in the same order; ``None`` means ``names``.
    source_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.kinds) != len(self.names):
            raise ValueError("joint names and kinds must have the same length")
        if self.source_names is not None and len(self.source_names) != len(self.names):
            raise ValueError("joint source names must have one entry per joint")

    @property
    def message_names(self) -> tuple[str, ...]:
        """Names of the joints in the controller's messages (``source_names`` or ``names``)."""
        return self.names if self.source_names is None else self.source_names

    @property
    def columns(self) -> tuple[str, ...]:
        """File column names with unit suffix, e.g. ``("q1_mm", "q2_deg", ...)``."""
        return tuple(f"{name}_{FILE_UNIT[kind]}" for name, kind in zip(self.names, self.kinds))

    @property
    def to_si(self) -> Array:
        """Factor from file units to SI for each joint, shape ``(n_joints,)``."""
        return np.array([TO_SI[kind] for kind in self.kinds])

    def __len__(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class ForwardResult:
    """Batched output of a forward model.

    Attributes
    ----------
    position : ndarray, shape (N, 3)
        Tool-centre position in the world frame, m.
    wrench : ndarray, shape (N, 6)
        Gravity wrench in the sensor frame ``[Fx, Fy, Fz, Tx, Ty, Tz]``, N and N·m.
    assembled : ndarray of bool, shape (N,)
        True where the mechanism closes, so that the model is defined.
    valid : ndarray of bool, shape (N,)
        True where the configuration is assembled and within the workspace limits.
    rotation : ndarray, shape (N, 3, 3), optional
        Tool orientation in the frame of ``position`` (robots on the generic core).
    joint_origins : ndarray, shape (N, n_joints, 3), optional
        Origins of the frames the joints move, base frame, m (serial chains: what the
        joint-box sampler checks above the mounting plane, from the same evaluation).
    """

    position: Array
    wrench: Array
    assembled: NDArray[np.bool_]
    valid: NDArray[np.bool_]
    rotation: Array | None = None
    joint_origins: Array | None = None


@dataclass(frozen=True)
class JacobianResult:
    """Forward output with its derivatives with respect to every parameter.

    Attributes
    ----------
    forward : ForwardResult
        The values.
    d_position : ndarray, shape (N, 3, P)
        ∂position/∂p, m per SI unit of each parameter.
    d_wrench : ndarray, shape (N, 6, P)
        ∂wrench/∂p, N (or N·m) per SI unit of each parameter.

    The derivative arrays may be non-contiguous views (the MedRUE computes them
    parameter-major); ``reshape`` copies when it must.
    """

    forward: ForwardResult
    d_position: Array
    d_wrench: Array


class Robot(abc.ABC):
    """A robot model: parameters, joints, forward model and its Jacobians."""

    #: Short name used on the command line, e.g. ``"medrue"``.
    name: str
    #: The parameter registry.
    params: ParameterSpec
    #: The joint registry.
    joints: JointSpec
    #: Parameters to keep at their nominal value where the wrench cannot tell two
    #: parameters apart exactly (ties of the identifiability analysis), first listed first.
    tie_preference: tuple[str, ...] = ()
    #: On other exact ties, keep the parameter of one kind the wrench sees best
    #: (:func:`wrenchcal.jacobian.tie_groups`); the MedRUE keeps the paper's order.
    tie_by_strength: bool = False
    #: One-sigma manufacturing tolerances: the prior of a calibration (:mod:`wrenchcal.priors`).
    tolerances: Tolerances = Tolerances()

    @abc.abstractmethod
    def forward(self, q: Array, p: Array | None = None) -> ForwardResult:
        """Evaluate the model for joint array ``q`` (N, n_joints) at parameters ``p`` (P,)."""

    @abc.abstractmethod
    def jacobians(self, q: Array, p: Array | None = None) -> JacobianResult:
        """Evaluate the model and its exact derivatives with respect to ``p``."""

    def wrench_jacobians(self, q: Array, p: Array | None = None) -> tuple[NDArray[np.bool_], Array]:
        """``jacobians(q, p).forward.assembled`` (N,) and ``.d_wrench`` (N, 6, P) only (a robot may skip the rest)."""
        result = self.jacobians(q, p)
        return result.forward.assembled, result.d_wrench

    def check_joints(self, q: object, name: str = "q") -> Array:
        """Convert ``q`` to a finite float array of shape ``(N, n_joints)``.

        A single configuration of shape ``(n_joints,)`` is accepted as ``(1, n_joints)``.

        Raises
        ------
        ValueError
            If the shape is not ``(N, n_joints)`` or a value is not finite.
        """
        from wrenchcal.checks import check_joint_array

        return check_joint_array(q, len(self.joints), name)

    def check_params(self, p: object | None) -> Array:
        """The nominal parameters if ``p`` is None, else ``p`` checked to shape ``(P,)``."""
        from wrenchcal.checks import check_parameter_vector

        if p is None:
            return np.array(self.params.nominal)
        return check_parameter_vector(p, len(self.params))


@dataclass(frozen=True)
class FlangeResult:
    """A kinematic model's output: the flange pose in the base frame, batched.

    Attributes
    ----------
    rotation : ndarray, shape (N, 3, 3)
    translation : ndarray, shape (N, 3)
        m.
    assembled : ndarray of bool, shape (N,)
        True where the mechanism closes (always, for a serial chain).
    valid : ndarray of bool, shape (N,)
        ``assembled`` and within the joint and mechanism limits.
    omega, velocity : ndarray, shape (K, 3, N), or None
        Twist-form Jacobian for the model's K parameters (see
        :mod:`wrenchcal.robots.core`); None unless asked for.
    joint_origins : ndarray, shape (N, n_joints, 3), or None
        Origins of the frames the joints move, base frame, m, where the model has them.
    """

    rotation: Array
    translation: Array
    assembled: NDArray[np.bool_]
    valid: NDArray[np.bool_]
    omega: Array | None = None
    velocity: Array | None = None
    joint_origins: Array | None = None


class GravityRobot(Robot):
    """A kinematic model on the generic gravity-wrench core (:mod:`wrenchcal.robots.core`).

    Subclasses set ``name``, ``joints``, ``params`` (kinematic parameters first,
    then the core's), ``core`` (a :class:`~wrenchcal.robots.core.GravityCore`
    whose ``offset`` is the number of kinematic parameters), ``workspace`` and
    ``joint_speeds``, and implement :meth:`flange`.
    """

    core: GravityCore
    #: The sampler of the robot's configuration pools (:mod:`wrenchcal.workspace`).
    workspace: WorkspaceSampler
    #: Joint speeds used to order a plan, SI per s, shape ``(n_joints,)``.
    joint_speeds: Array

    @property
    def n_kinematic(self) -> int:
        """Number of kinematic parameters (the first entries of ``p``)."""
        return self.core.offset

    @abc.abstractmethod
    def flange(self, q: Array, p_kinematic: Array, jacobian: bool = False) -> FlangeResult:
        """The flange pose for joints ``q`` (N, n_joints) at kinematic parameters (K,)."""

    def forward(self, q: Array, p: Array | None = None) -> ForwardResult:
        """Tool position, gravity wrench (sensor frame) and tool orientation for joints ``q``.

        Parameters
        ----------
        q : ndarray, shape (N, n_joints)
            Joints, SI.
        p : ndarray, shape (P,), optional
            Parameters, SI; nominal if omitted.
        """
        q = self.check_joints(q)
        p = self.check_params(p)
        flange = self.flange(q, p[: self.n_kinematic])
        frames = self.core.frames(p)
        return ForwardResult(
            self.core.position(flange.rotation, flange.translation, frames),
            self.core.wrench(flange.rotation, frames),
            flange.assembled,
            flange.valid,
            self.core.tool_rotation(flange.rotation, frames),
            flange.joint_origins,
        )

    def jacobians(self, q: Array, p: Array | None = None) -> JacobianResult:
        """The forward model with exact ∂position/∂p (N, 3, P) and ∂wrench/∂p (N, 6, P).

        The derivatives are computed parameter-major and returned as views.
        """
        q = self.check_joints(q)
        p = self.check_params(p)
        flange = self.flange(q, p[: self.n_kinematic], jacobian=True)
        assert flange.omega is not None and flange.velocity is not None
        frames = self.core.frames(p)
        rot, trans = flange.rotation, flange.translation
        forward = ForwardResult(
            self.core.position(rot, trans, frames), self.core.wrench(rot, frames), flange.assembled, flange.valid, self.core.tool_rotation(rot, frames)
        )
        n_params = len(self.params)
        d_position = self.core.position_jacobian(p, rot, trans, flange.omega, flange.velocity, frames, n_params)
        d_wrench = self.core.wrench_jacobian(p, rot, flange.omega, frames, n_params)
        return JacobianResult(forward, d_position.transpose(2, 1, 0), d_wrench.transpose(2, 1, 0))

    def wrench_jacobians(self, q: Array, p: Array | None = None) -> tuple[NDArray[np.bool_], Array]:
        """``jacobians(q, p).forward.assembled`` (N,) and ``.d_wrench`` (N, 6, P) only, equal bit for bit.

        The pool analyses need no position, tool orientation or wrench value:
        about a quarter less work than :meth:`jacobians`. ``d_wrench`` is a view
        of a parameter-major ``(P, 6, N)`` array.
        """
        q = self.check_joints(q)
        p = self.check_params(p)
        flange = self.flange(q, p[: self.n_kinematic], jacobian=True)
        assert flange.omega is not None
        d_wrench = self.core.wrench_jacobian(p, flange.rotation, flange.omega, self.core.frames(p), len(self.params))
        return flange.assembled, d_wrench.transpose(2, 1, 0)

    def tool_rotation(self, q: Array, p: Array | None = None) -> Array:
        """Tool orientation (N, 3, 3) in the frame of the reported positions."""
        result = self.forward(q, p)
        assert result.rotation is not None
        return result.rotation


def speeds_from_table(motion: dict, joints: JointSpec) -> Array:
    """Joint speeds (n_joints,) SI/s from a robot file's ``[motion]`` table.

    Keys are the joint's file column plus ``_per_s``: ``q1_mm_per_s``,
    ``shoulder_pan_joint_deg_per_s``.

    Raises
    ------
    ValueError
        Naming the missing keys, or for a speed that is not a positive number.
    """
    missing = [f"{c}_per_s" for c in joints.columns if f"{c}_per_s" not in motion]
    if missing:
        raise ValueError(f"[motion] lacks {', '.join(missing)}")
    values = [motion[f"{c}_per_s"] for c in joints.columns]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in values):
        raise ValueError("[motion]: joint speeds must be positive numbers")
    return np.array([float(v) for v in values]) * joints.to_si
