"""Plausibility and sensor checks: is this recording what the model says it is?

A fit always returns numbers. Before and after it, wrenchcal asks whether the
numbers can be those of a tool hanging from a force-torque sensor; each failed
check is one :class:`Finding`, named with the suspect column and, where there is
one, the factor it is off by. ``severity="inconsistent"`` makes the verdict
``inconsistent`` (:mod:`wrenchcal.verdict`); ``"note"`` is printed and kept.

Checks (thresholds are module constants, documented in ``docs/calibration.md``):

* **Frozen or saturated channel**: the samples of a configuration (at least
  three) do not change at all on some channel. Fewer than half of the
  configurations: they are left out of the fit (a note). Half or more: a frozen
  sensor or a logger repeating one message (inconsistent).
* **Dead channel**: a channel reads one value in every configuration (inconsistent).
* **Mass from the forces**: the median force magnitude over ``g`` against the
  start mass. Off by more than :data:`MASS_RATIO_LIMIT` either way (a force unit
  error: kN logged as N is 1/1000): inconsistent. Off by more than 2×: a note,
  and the fit starts from the measured mass.
* **Lever arm from the torques**: ``T = r × F + c`` fitted by linear least
  squares, before the model; ``|r|`` beyond the robot's ``cog_radius`` (N·mm
  logged as N·m puts it 1000× too far): inconsistent.
* **After the fit**: the tool's centre of gravity further than ``cog_radius``,
  a fitted mass that is not positive (a sensor that reports the wrench with the
  opposite sign fits the weight as a negative mass), or one off by more than
  :data:`MASS_RATIO_LIMIT`, a median force or
  torque residual above :data:`RESIDUAL_SHARE_LIMIT` of the weight or of the gravity
  torque (no single mass and lever explain the readings: a wrong sensor frame,
  the wrong robot, a cable), or more than :data:`FLAGGED_SHARE_LIMIT` of the
  configurations flagged as outliers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wrenchcal.robots.base import WRENCH_COLUMNS

Array = NDArray[np.float64]

#: Standard gravity, m/s² (the model's).
G = 9.80665
#: A measured mass further than this factor from the start mass is a unit error, not a tool.
MASS_RATIO_LIMIT = 30.0
#: A measured mass further than this factor from the start mass starts the fit there.
MASS_RESTART_RATIO = 2.0
#: A median force residual above this share of the weight (torque: of the weight × the lever) is a model that does not explain the data.
RESIDUAL_SHARE_LIMIT = 0.1
#: More flagged configurations than this share is a model that does not explain the data.
FLAGGED_SHARE_LIMIT = 0.25
#: Units a factor is named after: factor → what it suggests.
_UNIT_FACTORS = ((1000.0, "a factor 1000: N·mm for N·m, or kN for N?"), (9.80665, "a factor g: kgf for N?"), (4.448, "a factor 4.45: lbf for N?"))

FORCES = ", ".join(WRENCH_COLUMNS[:3])
TORQUES = ", ".join(WRENCH_COLUMNS[3:])


@dataclass(frozen=True)
class Finding:
    """One failed plausibility check.

    Attributes
    ----------
    check : str
        ``frozen_channel``, ``frozen_sensor``, ``dead_channel``, ``mass``,
        ``cog_distance``, ``force_residual``, ``torque_residual``, ``flagged``,
        ``prior_conflict`` (:func:`wrenchcal.calibrate.prior_conflicts`).
    columns : str
        The suspect column(s), e.g. ``"Tx_Nm, Ty_Nm, Tz_Nm"``.
    message : str
        One line: what is wrong, the factor, the likely cause.
    severity : {"inconsistent", "note"}
    factor : float or None
        How far off the value is (measured / expected), where that means something.
    """

    check: str
    columns: str
    message: str
    severity: str
    factor: float | None = None

    def as_dict(self) -> dict[str, object]:
        """JSON-ready (``calibration.plausibility[]``)."""
        return {"check": self.check, "columns": self.columns, "severity": self.severity, "factor": self.factor, "message": self.message}


def _unit_hint(factor: float) -> str:
    """``" (a factor 1000: ...)"`` when ``factor`` (≥ 1) is near a unit conversion, else ``""``."""
    for unit, hint in _UNIT_FACTORS:
        if abs(math.log(factor / unit)) < math.log(1.3):
            return f" ({hint})"
    return ""


def _ratio_text(ratio: float) -> tuple[float, str]:
    """``(factor ≥ 1, "12.3× the" | "1/1000 of the")``."""
    if ratio >= 1.0:
        return ratio, f"{ratio:.3g}× the"
    return 1.0 / ratio, f"1/{1.0 / ratio:.3g} of the"


def check_samples(config_ids: tuple[str, ...], frozen: NDArray[np.bool_] | None, wrench: Array) -> list[Finding]:
    """Frozen, saturated and dead channels, from the prepared data.

    Parameters
    ----------
    config_ids : tuple of str, length n
    frozen : ndarray of bool, shape (n, 6), or None
        :attr:`wrenchcal.calibrate.PreparedData.frozen`.
    wrench : ndarray, shape (n, 6)
        Mean wrench per configuration, N and N·m.
    """
    findings: list[Finding] = []
    n = len(config_ids)
    dead = [c for k, c in enumerate(WRENCH_COLUMNS) if n > 1 and np.ptp(wrench[:, k]) == 0.0]
    if dead:
        findings.append(Finding("dead_channel", ", ".join(dead), f"{', '.join(dead)} read(s) one value in all {n} configurations: a dead channel, or one the logger did not record", "inconsistent"))
    if frozen is None or not np.any(frozen):
        return findings
    poses = np.flatnonzero(np.any(frozen, axis=1))
    channels = ", ".join(c for k, c in enumerate(WRENCH_COLUMNS) if np.any(frozen[:, k]))
    listed = ", ".join(config_ids[k] for k in poses[:5]) + (", …" if len(poses) > 5 else "")
    if len(poses) >= 0.5 * n:
        findings.append(Finding(
            "frozen_sensor", channels,
            f"{channels}: the samples of {len(poses)} of {n} configurations do not vary at all (a frozen sensor, or a logger repeating one message): constant readings cannot be trusted",
            "inconsistent",
        ))
    else:
        findings.append(Finding(
            "frozen_channel", channels,
            f"{channels}: the samples of {len(poses)} configuration(s) ({listed}) do not vary at all (frozen or saturated): left out of the fit",
            "note",
        ))
    return findings


def measured_mass(wrench: Array) -> float:
    """The tool's mass from the forces alone: median ``|F|`` over g, kg (the bias is small against a tool's weight)."""
    return float(np.median(np.linalg.norm(wrench[:, :3], axis=1)) / G)


def check_mass_before_fit(wrench: Array, start_mass: float) -> tuple[list[Finding], float | None]:
    """The forces' mass against the start mass: findings, and the mass to start the fit from (None: the start's).

    Parameters
    ----------
    wrench : ndarray, shape (n, 6)
        Mean wrench per configuration, N and N·m.
    start_mass : float
        The robot file's (or ``--params``') tool mass, kg.
    """
    mass = measured_mass(wrench)
    if not (mass > 0.0 and start_mass > 0.0):
        return [], None
    factor, text = _ratio_text(mass / start_mass)
    if factor > MASS_RATIO_LIMIT:
        return [Finding(
            "mass", FORCES,
            f"{FORCES}: the force magnitudes (median {mass * G:.4g} N) imply a {mass * 1e3:.4g} g tool, {text} start mass {start_mass * 1e3:.4g} g{_unit_hint(factor)}",
            "inconsistent", mass / start_mass,
        )], None
    if factor > MASS_RESTART_RATIO:
        return [Finding(
            "mass", FORCES,
            f"{FORCES}: the forces imply a {mass:.4g} kg tool, {text} start mass {start_mass:.4g} kg: the fit starts from the measured mass (is [tool] mass_kg right?)",
            "note", mass / start_mass,
        )], mass
    return [], None


def check_lever_before_fit(wrench: Array, cog_start: Array, cog_radius: float) -> list[Finding]:
    """The torques' lever arm against the plausible radius, before any fit.

    The gravity torque is ``T = r × (F − b_F) + b_T = r × F + c`` with the
    constant ``c = b_T − r × b_F``: linear in the lever ``r`` and ``c``
    whatever the force bias, so least squares over the configurations gives the
    centre of gravity's distance from the sensor without the model.

    Parameters
    ----------
    wrench : ndarray, shape (n, 6)
        Mean wrench per configuration, N and N·m.
    cog_start : ndarray, shape (3,)
        The start's centre of gravity in the sensor frame, m.
    cog_radius : float
        Largest plausible distance, m.
    """
    n = wrench.shape[0]
    if n < 3:
        return []
    f, t = wrench[:, :3], wrench[:, 3:]
    # T = -[F]x r + c : rows per configuration and axis
    skew = np.zeros((n, 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -f[:, 2], f[:, 1], -f[:, 0]
    skew -= skew.transpose(0, 2, 1)
    design = np.concatenate([-skew, np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2).reshape(-1, 6)
    sv = np.linalg.svd(design, compute_uv=False)
    if sv[-1] <= 1e-6 * sv[0]:
        return []  # the forces do not turn enough to separate the lever from the constant
    lever = np.linalg.lstsq(design, t.reshape(-1), rcond=None)[0][:3]
    distance, start_distance = float(np.linalg.norm(lever)), float(np.linalg.norm(cog_start))
    if distance <= cog_radius:
        return []
    hint, factor = "", None
    if start_distance > 1e-3:
        factor = distance / start_distance
        ratio, text = _ratio_text(factor)
        hint = f", {text} start's {start_distance * 1e3:.4g} mm{_unit_hint(ratio)}"
    return [Finding(
        "cog_distance", TORQUES,
        f"{TORQUES}: the torques against the forces put the tool's centre of gravity {distance * 1e3:.4g} mm from the sensor (limit {cog_radius * 1e3:.4g} mm, [tool] cog_radius_mm){hint}",
        "inconsistent", factor,
    )]


def check_fit(
    cog_sensor: Array,
    cog_start: Array,
    mass: float,
    start_mass: float,
    residuals: Array,
    used: NDArray[np.bool_],
    flagged: NDArray[np.bool_],
    cog_radius: float,
    lever_checked: bool = False,
) -> list[Finding]:
    """Checks of a fit's payload and residuals.

    Parameters
    ----------
    cog_sensor, cog_start : ndarray, shape (3,)
        Fitted and start centre of gravity in the sensor frame, m.
    mass, start_mass : float
        Fitted and start tool mass, kg.
    residuals : ndarray, shape (n, 6)
        Measured − calibrated mean wrench, N and N·m.
    used, flagged : ndarray of bool, shape (n,)
    cog_radius : float
        Largest plausible distance of the centre of gravity from the sensor, m.
    lever_checked : bool
        :func:`check_lever_before_fit` already found the centre of gravity too far: not again.
    """
    findings: list[Finding] = []
    distance, start_distance = float(np.linalg.norm(cog_sensor)), float(np.linalg.norm(cog_start))
    if distance > cog_radius and not lever_checked:
        hint = ""
        if start_distance > 1e-3:
            factor, text = _ratio_text(distance / start_distance)
            hint = f", {text} start's {start_distance * 1e3:.4g} mm{_unit_hint(factor)}"
        findings.append(Finding(
            "cog_distance", TORQUES,
            f"{TORQUES}: the torques put the tool's centre of gravity {distance * 1e3:.4g} mm from the sensor (limit {cog_radius * 1e3:.4g} mm, [tool] cog_radius_mm){hint}",
            "inconsistent", distance / start_distance if start_distance > 1e-3 else None,
        ))
    if mass <= 0.0:
        findings.append(Finding(
            "mass", FORCES,
            f"{FORCES}: the fitted tool mass is {mass:.4g} kg: a sensor reporting the wrench with the opposite sign "
            "(negate the six wrench columns), or a sensor frame upside down",
            "inconsistent", None,
        ))
    elif start_mass > 0:
        factor, text = _ratio_text(mass / start_mass)
        if factor > MASS_RATIO_LIMIT:
            findings.append(Finding("mass", FORCES, f"{FORCES}: the fitted tool mass {mass * 1e3:.4g} g is {text} start mass {start_mass * 1e3:.4g} g{_unit_hint(factor)}", "inconsistent", mass / start_mass))
    weight = abs(mass) * G
    r = residuals[used]
    if weight > 0 and len(r):
        # the median over configurations: a few bad poses are the outlier flags' business, a model that fails everywhere is this check's
        force = float(np.median(np.linalg.norm(r[:, :3], axis=1)))
        if force > RESIDUAL_SHARE_LIMIT * weight:
            findings.append(Finding(
                "force_residual", FORCES,
                f"{FORCES}: the median force residual ({force:.3g} N) is {force / weight:.0%} of the tool's weight {weight:.3g} N: no single mass explains the force magnitudes (a wrong sensor frame, the wrong robot, a cable pulling)",
                "inconsistent", force / weight,
            ))
        gravity_torque = weight * max(distance, 0.01)  # a centred tool: judge against a 10 mm lever
        torque = float(np.median(np.linalg.norm(r[:, 3:], axis=1)))
        if torque > RESIDUAL_SHARE_LIMIT * gravity_torque:
            findings.append(Finding(
                "torque_residual", TORQUES,
                f"{TORQUES}: the median torque residual ({torque:.3g} N·m) is {torque / gravity_torque:.0%} of the tool's gravity torque {gravity_torque:.3g} N·m: the torques do not match the forces times any lever arm",
                "inconsistent", torque / gravity_torque,
            ))
    n = len(flagged)
    if n and flagged.sum() > FLAGGED_SHARE_LIMIT * n:
        findings.append(Finding(
            "flagged", ", ".join(WRENCH_COLUMNS),
            f"{int(flagged.sum())} of {n} configurations are outliers of the fit (more than {FLAGGED_SHARE_LIMIT:.0%}): the model does not explain the recording",
            "inconsistent", float(flagged.sum()) / n,
        ))
    return findings
