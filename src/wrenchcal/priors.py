"""Priors: a robot's manufacturing tolerances, the prior of a maximum-a-posteriori calibration.

A calibration starts from the drawing (the nominal parameters, or ``--params``).
The drawing is not exact, but it is not arbitrary either: a link is machined to
a fraction of a millimetre, a joint offset set to a fraction of a degree. These
tolerances are robot data (:class:`Tolerances`): each entry of the augmented
vector ``(p, bias)`` gets an independent normal prior centred on the drawing,

.. math::

    p_j \\sim \\mathcal N(p_{0,j},\\ \\sigma_j^2),

and ``calibrate`` maximises the posterior: the prior enters the fit as one
extra weighted residual row per entry, ``(p_{0,j} - p_j)/\\sigma_j``
(:func:`wrenchcal.calibrate.calibrate`). The tolerance is the standard
deviation (1σ), not a bound.

Defaults (wrenchcal's choices, ``docs/calibration.md``): 0.5 mm on lengths and
0.1° on angles of the robot and the sensor mounting; 1° on the mounting of the
robot (a table is levelled less well than a joint is zeroed); wide for the
tool, which changes from job to job (centre of gravity 100 mm, mass the larger
of 1 kg and the nominal mass) and for the sensor bias (100 N, 10 N·m). The
MedRUE's are the paper's simulation errors (uniform ±2 mm, ±1°: σ = 1.15 mm,
0.58°). A robot file's ``[tolerances]`` section changes any of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from wrenchcal.params import ParameterSpec

Array = NDArray[np.float64]

#: Default largest distance of the tool's centre of gravity from the sensor origin, m
#: (a plausibility check: further is a unit error, N·mm logged as N·m).
DEFAULT_COG_RADIUS = 0.5


@dataclass(frozen=True)
class Tolerances:
    """One-sigma manufacturing tolerances of a robot, SI.

    Attributes
    ----------
    length : float
        Lengths of the robot and the sensor mounting, m.
    angle : float
        Angles of the robot and the sensor mounting, rad.
    mounting_angle : float or None
        Angles of the robot's mounting (the direction of gravity), rad; None:
        ``angle``.
    cog : float
        Each coordinate of the tool's centre of gravity, m.
    mass : float
        The tool's mass, kg: the prior's σ is the larger of this and the nominal mass.
    bias_force, bias_torque : float
        Each sensor bias, N and N·m.
    cog_radius : float
        The largest plausible distance of the tool's centre of gravity from the
        sensor origin, m (:mod:`wrenchcal.plausibility`).
    overrides : mapping of str to float
        Parameter name (``"dtheta2"``, not the file key) → its σ, SI.
    """

    length: float = 0.5e-3
    angle: float = math.radians(0.1)
    mounting_angle: float | None = math.radians(1.0)
    cog: float = 0.1
    mass: float = 1.0
    bias_force: float = 100.0
    bias_torque: float = 10.0
    cog_radius: float = DEFAULT_COG_RADIUS
    overrides: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        values = [self.length, self.angle, self.cog, self.mass, self.bias_force, self.bias_torque, self.cog_radius, *self.overrides.values()]
        if self.mounting_angle is not None:
            values.append(self.mounting_angle)
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError("tolerances must be finite and positive")

    def sigma(self, spec: ParameterSpec) -> Array:
        """The prior's σ of every entry of ``(p, bias)``, SI, shape ``(P + 6,)``.

        Raises
        ------
        ValueError
            If an override names no parameter of ``spec``.
        """
        from wrenchcal.robots.core import CENTRE_OF_GRAVITY, MASS, MOUNTING_ROTATION

        unknown = sorted(set(self.overrides) - set(spec.names))
        if unknown:
            raise ValueError(f"tolerance override(s) for unknown parameter(s): {', '.join(unknown)}")
        mounting = self.angle if self.mounting_angle is None else self.mounting_angle
        sigma = np.empty(len(spec) + 6)
        for j, (name, kind) in enumerate(zip(spec.names, spec.kinds)):
            if name in self.overrides:
                sigma[j] = self.overrides[name]
            elif name == MASS:
                sigma[j] = max(self.mass, float(spec.nominal[j]))
            elif name in CENTRE_OF_GRAVITY:
                sigma[j] = self.cog
            elif name in MOUNTING_ROTATION:
                sigma[j] = mounting
            else:
                sigma[j] = self.length if kind == "length" else self.angle
        sigma[len(spec) :] = np.repeat([self.bias_force, self.bias_torque], 3)
        return sigma

    def as_dict(self) -> dict[str, object]:
        """The tolerances in file units (the keys of a robot file's ``[tolerances]``)."""
        return {
            "length_mm": self.length * 1e3,
            "angle_deg": math.degrees(self.angle),
            "mounting_deg": math.degrees(self.angle if self.mounting_angle is None else self.mounting_angle),
            "cog_mm": self.cog * 1e3,
            "mass_kg": self.mass,
            "bias_force_N": self.bias_force,
            "bias_torque_Nm": self.bias_torque,
            "cog_radius_mm": self.cog_radius * 1e3,
            "overrides": dict(self.overrides),
        }


#: The MedRUE's tolerances: the paper's simulation errors (uniform ±2 mm, ±1°) as standard deviations.
MEDRUE_TOLERANCES = Tolerances(length=2e-3 / math.sqrt(3.0), angle=math.radians(1.0) / math.sqrt(3.0), mounting_angle=None)
