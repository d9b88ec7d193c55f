r"""The verdict: is the calibrated robot better than its drawing, and can we say so?

A calibration changes the parameters from the drawing ``p₀`` to an estimate
``p̂``. What the user cares about is the tool's error where the robot works:
its position (and, for a serial arm, its orientation) over the robot's target
workspace. wrenchcal predicts both from the posterior of the calibration,
``p_true ~ N(μ, Σ)`` (:mod:`wrenchcal.priors`; with ``--no-prior`` the
posterior is still computed, by a second, MAP fit, and judges the plain
estimate). Linearised at ``μ``, the error of a model ``p`` at a target
configuration ``i`` is ``J_i (p − p_true)`` (``J_i`` the Jacobian of the
quantity, position in m or orientation in rad, with respect to every
parameter), and its mean square over the target

.. math::

    E(p) = \overline{\|J_i (p - p_{true})\|^2} = (p - p_{true})^T M (p - p_{true}),
    \qquad M = \overline{J_i^T J_i}.

Under the posterior, with ``d₀ = p₀ − μ`` and ``d₁ = p̂ − μ``:

* predicted RMS of the drawing ``sqrt(d₀ᵀ M d₀ + tr(M Σ))`` and of the
  calibration ``sqrt(d₁ᵀ M d₁ + tr(M Σ))`` (``= sqrt(tr(M Σ))`` when ``p̂ = μ``);
* the gain ``Δ = E(p₀) − E(p̂)`` is linear in ``p_true``, hence normal, with mean
  ``d₀ᵀ M d₀ − d₁ᵀ M d₁`` and standard deviation ``2 ‖Σ^{1/2} M (p₀ − p̂)‖``; the
  probability that the calibration improved the robot is ``Φ(mean/sd)``;
* the tolerances alone predict ``sqrt(tr(M Λ⁻¹))`` for the drawing (before any data).

Each quantity is ``improves`` (probability ≥ :data:`IMPROVES_PROBABILITY`),
``not_better`` (the calibrated robot is expected worse: probability < ½) or
``inconclusive`` (the gain is within its own uncertainty). The verdict is

* ``inconsistent`` when a plausibility check failed (:mod:`wrenchcal.plausibility`):
  the model does not explain the data, and no prediction from it can be trusted;
* else ``not_better`` when any judged quantity is;
* else ``improves`` when every judged quantity improves;
* else ``inconclusive``.

For ``--fit payload`` the judged quantities are the gravity force and torque
(what payload identification is for), not the tool's pose, which it does not
change. Exit statuses: 0 for improves and inconclusive, 4 for not_better and
inconsistent (``--strict``: inconclusive too); the file is written either way,
with ``calibration.verdict``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from wrenchcal.plausibility import Finding
from wrenchcal.robots.base import Robot

Array = NDArray[np.float64]

#: The verdicts, in the order of :attr:`Verdict.verdict`'s documentation.
VERDICTS: tuple[str, ...] = ("improves", "inconclusive", "not_better", "inconsistent")
#: Verdicts that make ``calibrate`` exit with status 4.
FAILING_VERDICTS: tuple[str, ...] = ("not_better", "inconsistent")
#: A quantity improves when the posterior probability that its mean-square error fell is at least this.
IMPROVES_PROBABILITY = 0.99


@dataclass(frozen=True)
class QuantityPrediction:
    """The predicted error of one quantity over the target workspace, drawing against calibration.

    Attributes
    ----------
    name : str
        ``"position"``, ``"orientation"``, ``"force"`` or ``"torque"``.
    unit : str
        The unit of the RMS values (``mm``, ``deg``, ``N``, ``N·m``).
    drawing_rms, calibrated_rms : float
        Predicted RMS error of the drawing and of the calibrated robot, in ``unit``.
    tolerance_rms : float
        The drawing's RMS error the tolerances alone predict, in ``unit``.
    gain_mean, gain_sd : float
        Mean and standard deviation of the fall of the mean-square error, ``unit²``.
    probability_improved : float
        Posterior probability that the calibration lowered the mean-square error.
    status : {"improves", "inconclusive", "not_better"}
    """

    name: str
    unit: str
    drawing_rms: float
    calibrated_rms: float
    tolerance_rms: float
    gain_mean: float
    gain_sd: float
    probability_improved: float
    status: str

    def as_dict(self) -> dict[str, object]:
        """JSON-ready, keys with the unit (``drawing_rms_mm``, …)."""
        u = {"N·m": "Nm"}.get(self.unit, self.unit)
        return {
            f"drawing_rms_{u}": self.drawing_rms,
            f"calibrated_rms_{u}": self.calibrated_rms,
            f"tolerance_rms_{u}": self.tolerance_rms,
            f"gain_mean_{u}2": self.gain_mean,
            f"gain_sd_{u}2": self.gain_sd,
            "probability_improved": self.probability_improved,
            "status": self.status,
        }

    def sentence(self) -> str:
        """``position 6.95 → 4.61 mm (99.9% likely better)``."""
        return f"{self.name} {self.drawing_rms:.3g} → {self.calibrated_rms:.3g} {self.unit} ({self.probability_improved:.1%} likely better)"


@dataclass(frozen=True)
class Verdict:
    """The judgement of one calibration (``calibration.verdict`` and ``verdict_reason``).

    Attributes
    ----------
    verdict : {"improves", "inconclusive", "not_better", "inconsistent"}
    reason : str
        One plain sentence.
    quantities : tuple of QuantityPrediction
        The judged quantities.
    findings : tuple of Finding
        Every plausibility finding (notes included).
    """

    verdict: str
    reason: str
    quantities: tuple[QuantityPrediction, ...]
    findings: tuple[Finding, ...] = field(default=())

    @property
    def fails(self) -> bool:
        """True for the verdicts that exit with status 4."""
        return self.verdict in FAILING_VERDICTS


def _phi(z: float) -> float:
    """Standard normal distribution function."""
    return 0.5 * math.erfc(-z / math.sqrt(2.0))


def predict_quantity(
    name: str, unit: str, factor: float, m: Array, drawing: Array, estimate: Array, mean: Array, covariance: Array, prior_covariance: Array
) -> QuantityPrediction:
    """:class:`QuantityPrediction` from ``M`` (see the module docstring).

    Parameters
    ----------
    name, unit : str
    factor : float
        SI → ``unit`` (1e3 for mm, 180/π for degrees).
    m : ndarray, shape (P, P)
        ``mean_i J_iᵀ J_i`` over the target, SI.
    drawing, estimate, mean : ndarray, shape (P,)
        ``p₀``, ``p̂`` and the posterior mean ``μ``, SI.
    covariance, prior_covariance : ndarray, shape (P, P)
        Posterior ``Σ`` and prior ``Λ⁻¹``, SI.
    """
    d0, d1 = drawing - mean, estimate - mean
    trace = float(np.sum(m * covariance))
    e0, e1 = float(d0 @ m @ d0), float(d1 @ m @ d1)
    change = m @ (drawing - estimate)
    gain_mean = e0 - e1
    gain_sd = 2.0 * math.sqrt(max(float(change @ covariance @ change), 0.0))
    if gain_sd > 0:
        probability = _phi(gain_mean / gain_sd)
    else:
        probability = 0.5 if gain_mean == 0 else float(gain_mean > 0)
    status = "improves" if probability >= IMPROVES_PROBABILITY else ("not_better" if probability < 0.5 else "inconclusive")
    return QuantityPrediction(
        name, unit,
        drawing_rms=math.sqrt(max(e0 + trace, 0.0)) * factor,
        calibrated_rms=math.sqrt(max(e1 + trace, 0.0)) * factor,
        tolerance_rms=math.sqrt(max(float(np.sum(m * prior_covariance)), 0.0)) * factor,
        gain_mean=gain_mean * factor**2, gain_sd=gain_sd * factor**2, probability_improved=probability, status=status,
    )


def quantity_jacobians(robot: Robot, q: Array, p: Array, fit: str) -> list[tuple[str, str, float, Array]]:
    """The judged quantities' Jacobians at the target configurations: ``(name, unit, factor, J (N, 3, P))``.

    ``fit="all"``: the tool position (and, for serial arms, the tool
    orientation); ``fit="payload"``: the gravity force and torque in the sensor frame.
    """
    result = robot.jacobians(q, p)
    if fit == "payload":
        return [("force", "N", 1.0, result.d_wrench[:, :3]), ("torque", "N·m", 1.0, result.d_wrench[:, 3:])]
    out = [("position", "mm", 1e3, result.d_position)]
    from wrenchcal.tool_orientation import tool_angular_jacobian
    from wrenchcal.robots.base import GravityRobot

    if isinstance(robot, GravityRobot) and not (robot.core.layout.world_frame or robot.core.layout.tool_frame):
        out.append(("orientation", "deg", 180.0 / math.pi, tool_angular_jacobian(robot, q, p)))
    return out


def mean_information(jacobian: Array) -> Array:
    """``M = mean_i J_iᵀ J_i`` of a stack of Jacobians (N, d, P), shape (P, P)."""
    n = jacobian.shape[0]
    flat = jacobian.reshape(-1, jacobian.shape[2])
    return flat.T @ flat / n


def judge(quantities: list[QuantityPrediction], findings: list[Finding], extra_reason: str = "") -> Verdict:
    """The verdict (see the module docstring) with its one-sentence reason.

    ``extra_reason`` is appended to the reason (e.g. what gravity cannot see).
    """
    bad = [f for f in findings if f.severity == "inconsistent"]
    judged = "; ".join(q.sentence() for q in quantities)
    if bad:
        verdict, reason = "inconsistent", f"the model does not explain the data: {bad[0].message}" + (f" (and {len(bad) - 1} more check(s))" if len(bad) > 1 else "")
    elif any(q.status == "not_better" for q in quantities):
        worse = [q for q in quantities if q.status == "not_better"]
        verdict, reason = "not_better", f"the calibrated robot is predicted worse than its drawing: {'; '.join(q.sentence() for q in worse)}"
    elif quantities and all(q.status == "improves" for q in quantities):
        verdict, reason = "improves", f"predicted over the target workspace: {judged}"
    else:
        unsure = [q.name for q in quantities if q.status != "improves"]
        verdict, reason = "inconclusive", f"the predicted gain in {' and '.join(unsure)} is within its own uncertainty: {judged}"
    if extra_reason and verdict != "inconsistent":
        reason = f"{reason}; {extra_reason}"
    return Verdict(verdict, reason, tuple(quantities), tuple(findings))
