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
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wrenchcal.params import FILE_UNIT, TO_SI, ParameterSpec

Array = NDArray[np.float64]

#: Column names of the six wrench components in files, in the order of ``(N, 6)`` arrays.
WRENCH_COLUMNS: tuple[str, ...] = ("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm")

#: Column names of the tool-centre position in files (world frame).
POSITION_COLUMNS: tuple[str, ...] = ("x_mm", "y_mm", "z_mm")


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
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]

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
    """

    position: Array
    wrench: Array
    assembled: NDArray[np.bool_]
    valid: NDArray[np.bool_]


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

    @abc.abstractmethod
    def forward(self, q: Array, p: Array | None = None) -> ForwardResult:
        """Evaluate the model for joint array ``q`` (N, n_joints) at parameters ``p`` (P,)."""

    @abc.abstractmethod
    def jacobians(self, q: Array, p: Array | None = None) -> JacobianResult:
        """Evaluate the model and its exact derivatives with respect to ``p``."""

    def check_joints(self, q: object, name: str = "q") -> Array:
        """Convert ``q`` to a finite float array of shape ``(N, n_joints)``.

        A single configuration of shape ``(n_joints,)`` is accepted as ``(1, n_joints)``.

        Raises
        ------
        ValueError
            If the shape is not ``(N, n_joints)`` or a value is not finite.
        """
        arr = np.asarray(q, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        n_joints = len(self.joints)
        if arr.ndim != 2 or arr.shape[1] != n_joints:
            raise ValueError(f"{name} must have shape (N, {n_joints}), got {np.shape(q)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite")
        return arr

    def check_params(self, p: object | None) -> Array:
        """The nominal parameters if ``p`` is None, else ``p`` checked to shape ``(P,)``."""
        from wrenchcal.params import check_parameter_vector

        if p is None:
            return np.array(self.params.nominal)
        return check_parameter_vector(p, len(self.params))
