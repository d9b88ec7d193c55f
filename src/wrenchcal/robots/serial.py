"""A serial arm (from a URDF or a DH table) on the generic gravity-wrench core.

The kinematic model is a :class:`~wrenchcal.robots.chain.Chain` from the base
frame to the flange; the core (:mod:`wrenchcal.robots.core`, layout
:data:`~wrenchcal.robots.core.ARM_LAYOUT`) adds the mounting (gravity in the base
frame), the sensor mounting, the tool's mass and centre of gravity and a fixed
tool centre point. Positions and orientations are reported in the base frame.
A configuration is valid where every joint is within its limits (a serial chain
always assembles).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from wrenchcal.params import Parameter, ParameterSpec
from wrenchcal.priors import Tolerances
from wrenchcal.robots.base import Array, FlangeResult, GravityRobot, JointSpec
from wrenchcal.robots.chain import Chain, evaluate_chain, joint_limits
from wrenchcal.robots.core import ARM_LAYOUT, SENSOR_POSITION, GravityCore, core_parameters

if TYPE_CHECKING:
    from wrenchcal.workspace import WorkspaceSampler


class SerialArm(GravityRobot):
    """A serial arm: a chain plus the generic core.

    Parameters
    ----------
    name : str
        Robot name, e.g. ``"ur5e"``.
    chain : Chain
        Base frame to flange, with its error parameters.
    joints : JointSpec
        Joint names (file columns ``<name>_deg`` / ``_mm``) and controller names.
    core_nominal : dict of str to float
        Nominal core parameters by name, SI (``alpha0``… mounting, ``xS``… sensor
        frame in the flange frame, ``xG``… centre of gravity in the flange frame, ``m``).
    tcp : ndarray, shape (3,)
        Tool centre point in the sensor frame, m.
    workspace : WorkspaceSampler
        The pool sampler (:class:`~wrenchcal.workspace.JointBoxWorkspace`).
    joint_speeds : ndarray, shape (n_joints,)
        Joint speeds for plan ordering, rad/s or m/s.
    description : str
        Where the robot comes from (built-in name or file path), for reports.
    tolerances : Tolerances, optional
        One-sigma manufacturing tolerances, the calibration's prior; default
        :class:`~wrenchcal.priors.Tolerances` (0.5 mm, 0.1°).
    """

    #: The lever arm is p_G − p_S: keep the sensor position (a drawing value that
    #: also places the tool centre) and identify the centre of gravity.
    tie_preference = SENSOR_POSITION
    #: A URDF's rounded angles (rpy 1.5708) make weak twins of strong error rotations.
    tie_by_strength = True

    def __init__(
        self,
        name: str,
        chain: Chain,
        joints: JointSpec,
        core_nominal: dict[str, float],
        tcp: Array,
        workspace: WorkspaceSampler,
        joint_speeds: Array,
        description: str = "",
        tolerances: Tolerances | None = None,
    ) -> None:
        if len(joints) != len(chain.joints):
            raise ValueError("joint spec and chain disagree on the number of joints")
        self.name = name
        self.chain = chain
        self.joints = joints
        kinematic: list[Parameter] = list(chain.parameters)
        self.params = ParameterSpec(kinematic + core_parameters(ARM_LAYOUT, core_nominal))
        self.core = GravityCore(ARM_LAYOUT, offset=len(kinematic), tcp=tcp)
        self.workspace = workspace
        self.joint_speeds = np.asarray(joint_speeds, dtype=float)
        self.description = description
        if tolerances is not None:
            self.tolerances = tolerances
        self.joint_min, self.joint_max = joint_limits(chain)

    def flange(self, q: Array, p_kinematic: Array, jacobian: bool = False) -> FlangeResult:
        """The flange pose in the base frame (see :func:`~wrenchcal.robots.chain.evaluate_chain`)."""
        pose = evaluate_chain(self.chain, q, p_kinematic, jacobian=jacobian)
        assembled = np.ones(q.shape[0], dtype=bool)
        valid = self.within_limits(q)
        if not jacobian:
            return FlangeResult(pose.rotation, pose.translation, assembled, valid, joint_origins=pose.joint_origins)
        assert pose.omega is not None and pose.velocity is not None
        return FlangeResult(pose.rotation, pose.translation, assembled, valid, pose.omega.transpose(2, 1, 0), pose.velocity.transpose(2, 1, 0))

    def within_limits(self, q: Array) -> NDArray[np.bool_]:
        """True where every joint of ``q`` (N, n_joints) is within its limits."""
        return np.all((q >= self.joint_min) & (q <= self.joint_max), axis=1)

    def joint_origins(self, q: Array, p: Array | None = None) -> Array:
        """Origins of the frames each joint moves, in the base frame, (N, n_joints, 3), m.

        With the tool centre they bound where the arm's links are: the joint-box
        sampler keeps them above the mounting plane.
        """
        q = self.check_joints(q)
        p = self.check_params(p)
        origins = evaluate_chain(self.chain, q, p[: self.n_kinematic]).joint_origins
        assert origins is not None
        return origins
