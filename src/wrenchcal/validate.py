"""Accuracy before and after calibration (paper §4.3), and its physical limit.

For every validation configuration the *desired* position is computed with the
parameters the controller believes (nominal before calibration, identified after)
and the *actual* position with the actual parameters (simulation) or a
measurement; ``E = desired − actual`` and the composed error ``‖E‖`` (paper §4.3,
Loop 2). The wrench errors are computed the same way with Eq. 17.

The physical limit: with the covariance ``Σ_p`` of the identified parameters,
the first-order prediction of the position error at a configuration is
``Σ_x = J_x Σ_p J_xᵀ`` (3×3), with ``J_x = ∂position/∂p`` restricted to the
identified parameters. Its root-mean-square composed error is
``sqrt(trace Σ_x)``: the Cramér–Rao bound of the position accuracy when ``Σ_p``
is the inverse Fisher information (weights 1/σ, known σ) — no unbiased
calibration from the same data can do better on average.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, overload

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import InputError
from wrenchcal.robots.base import WRENCH_COLUMNS, ForwardResult, Robot

if TYPE_CHECKING:
    from wrenchcal.recording import Recording

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Errors:
    """Errors of a parameter set against the actual robot on validation configurations.

    Attributes
    ----------
    position : ndarray, shape (N, 3)
        Position error ``E_x, E_y, E_z`` (desired − actual), m.
    position_norm : ndarray, shape (N,)
        Composed position error, m.
    force_norm : ndarray, shape (N,)
        Composed force error ``‖f_desired − f_actual‖``, N.
    torque_norm : ndarray, shape (N,)
        Composed torque error, N·m.
    """

    position: Array
    position_norm: Array
    force_norm: Array
    torque_norm: Array


def errors_against(robot: Robot, q: Array, p_believed: Array, p_actual: Array) -> Errors:
    """Position and wrench errors of ``p_believed`` against ``p_actual`` at ``q`` (N, n_joints).

    Raises
    ------
    ValueError
        If a configuration cannot be assembled with either parameter set.
    """
    return errors_between(robot.forward(q, p_believed), robot.forward(q, p_actual))


def errors_between(believed: ForwardResult, actual: ForwardResult) -> Errors:
    """Errors of one forward evaluation against another at the same configurations.

    Lets a caller evaluate the actual robot once for several believed parameter sets.

    Raises
    ------
    ValueError
        If a configuration is not assembled in either.
    """
    bad = ~(believed.assembled & actual.assembled)
    if np.any(bad):
        raise ValueError(f"{int(np.count_nonzero(bad))} validation configuration(s) cannot be assembled")
    dx = believed.position - actual.position
    dw = believed.wrench - actual.wrench
    return Errors(dx, np.linalg.norm(dx, axis=1), np.linalg.norm(dw[:, :3], axis=1), np.linalg.norm(dw[:, 3:], axis=1))


@overload
def predicted_position_rms(robot: Robot, q: Array, p: Array, free: NDArray[np.intp], covariance: Array, chunk: int = 8192) -> Array: ...  # noqa: E704


@overload
def predicted_position_rms(  # noqa: E704
    robot: Robot, q: Array, p: Array, free: NDArray[np.intp], covariance: dict[str, Array], chunk: int = 8192
) -> dict[str, Array]: ...


def predicted_position_rms(
    robot: Robot, q: Array, p: Array, free: NDArray[np.intp], covariance: Array | dict[str, Array], chunk: int = 8192
) -> Array | dict[str, Array]:
    """First-order (Cramér–Rao) RMS composed position error at each configuration.

    Parameters
    ----------
    robot : Robot
    q : ndarray, shape (N, n_joints)
    p : ndarray, shape (P,)
        Parameters at which the position Jacobian is evaluated (the identified ones).
    free : ndarray of int, shape (k,)
        Indices of the identified parameters, in the order of ``covariance``.
    covariance : ndarray, shape (k, k), or dict of them
        Covariance of the identified parameters, SI; a dict evaluates several
        covariances on one Jacobian evaluation.
    chunk : int
        Configurations per Jacobian evaluation (bounds memory).

    Returns
    -------
    ndarray, shape (N,), or dict of them (same keys as ``covariance``)
        ``sqrt(trace(J_x Σ_p J_xᵀ))``, m.
    """
    covariances = covariance if isinstance(covariance, dict) else {"": covariance}
    for name, cov in covariances.items():
        if np.shape(cov) != (len(free), len(free)):
            label = f"covariance {name!r}" if name else "covariance"
            raise ValueError(f"{label} must have shape ({len(free)}, {len(free)}), got {np.shape(cov)}")
    out = {name: np.empty(q.shape[0]) for name in covariances}
    for start in range(0, q.shape[0], chunk):
        jx = robot.jacobians(q[start : start + chunk], p).d_position[:, :, free]  # (n, 3, k)
        for name, cov in covariances.items():
            out[name][start : start + chunk] = np.sqrt(np.sum((jx @ np.asarray(cov, dtype=float)) * jx, axis=(1, 2)))
    return out if isinstance(covariance, dict) else out[""]


#: Status of a result that was computed (failures raise instead).
STATUS_OK = "ok"

#: The residual sets of :func:`validate_recording`, in order: nominal model without bias,
#: nominal kinematics with the calibrated bias, calibrated model with its bias.
VALIDATION_CASES: tuple[str, ...] = ("before", "bias_only", "after")


@dataclass(frozen=True)
class ValidationResult:
    """Wrench residuals of a held-out recording, before and after calibration (:func:`validate_recording`).

    Attributes
    ----------
    robot : str
        The robot's name.
    config_ids : tuple of str, length n
        The held-out configurations.
    residuals : dict of str to ndarray, shape (n, 6)
        ``"before"``, ``"bias_only"``, ``"after"``: measured mean wrench minus the
        model (:data:`VALIDATION_CASES`), N and N·m.
    document : dict
        The JSON document of ``wrenchcal validate --json`` (:meth:`as_dict`).
    status : str
        ``"ok"`` (a recording that cannot be validated raises :class:`~wrenchcal.errors.InputError`).
    message : str
        One line: the mean composed force residual before and after.
    """

    robot: str
    config_ids: tuple[str, ...]
    residuals: dict[str, Array] = field(repr=False)
    document: dict[str, Any] = field(repr=False)
    status: str = STATUS_OK
    message: str = ""

    @property
    def success(self) -> bool:
        """True when :attr:`status` is ``"ok"``."""
        return self.status == STATUS_OK

    def as_dict(self) -> dict[str, Any]:
        """The statistics as JSON (the keys of ``wrenchcal validate --json``: robot, params, data,
        configurations, force_N, torque_Nm, per_axis_rms_after)."""
        return self.document

    def table_lines(self) -> list[str]:
        """The table ``wrenchcal validate`` prints: mean, median, max and std of each composed residual."""
        lines = [f"{'':20s} {'mean':>10s} {'median':>10s} {'max':>10s} {'std':>10s}   (composed residual of each configuration's mean)"]
        for key in ("force_N", "torque_Nm"):
            for when in VALIDATION_CASES:
                s = self.document[key][when]
                lines.append(f"{key + ' ' + when:20s} {s['mean']:10.5f} {s['median']:10.5f} {s['max']:10.5f} {s['std']:10.5f}")
        change = self.document["tcp_change"]
        moved = f"tool moved by the calibration on these configurations: position RMS {change['position_mm']['rms']:.3f} mm, max {change['position_mm']['max']:.3f} mm"
        if "orientation_deg" in change:
            moved += f"; orientation RMS {change['orientation_deg']['rms']:.4f} deg, max {change['orientation_deg']['max']:.4f} deg"
        return lines + [moved]


#: Two configurations are the same pose when every joint differs by less than this, in file units (0.5° or 0.5 mm).
SAME_POSE_TOLERANCE = 0.5


def coinciding_poses(robot: Robot, q: Array, others: Array) -> NDArray[np.bool_]:
    """Which rows of ``q`` (n, n_joints, SI) coincide with a row of ``others`` (every joint within 0.5° or 0.5 mm), (n,)."""
    to_file = 1.0 / np.asarray(robot.joints.to_si)
    same = np.zeros(q.shape[0], dtype=bool)
    for start in range(0, q.shape[0], 256):
        diff = np.abs(q[start : start + 256, None, :] - others[None, :, :]) * to_file
        same[start : start + 256] = np.any(np.all(diff < SAME_POSE_TOLERANCE, axis=2), axis=1)
    return same


def calibration_context(path: str | os.PathLike[str], robot: Robot) -> tuple[Array | None, Array | None]:
    """A calibrated parameter file's own configurations and drawing: ``(q (m, n_joints) SI or None, p_drawing (P,) SI or None)``.

    Read from ``calibration.poses`` and ``calibration.prior.parameters[].drawing``
    (files from older versions have neither: None). Entries that do not fit the
    robot are ignored, never an error: the parameters themselves were checked.
    """
    from wrenchcal.io import load_json

    document = load_json(path, "parameter file")
    cal = document.get("calibration") if isinstance(document, dict) else None
    if not isinstance(cal, dict):
        return None, None
    q = None
    poses = cal.get("poses")
    if isinstance(poses, dict) and poses.get("columns") == list(robot.joints.columns):
        try:
            joints = np.asarray(poses.get("joints"), dtype=float)
            if joints.ndim == 2 and joints.shape[1] == len(robot.joints.columns) and np.all(np.isfinite(joints)):
                q = joints * np.asarray(robot.joints.to_si)
        except (TypeError, ValueError):
            q = None
    drawing = None
    prior = cal.get("prior")
    table = prior.get("parameters") if isinstance(prior, dict) else None
    if isinstance(table, dict):
        values = {key: entry.get("drawing") for key, entry in table.items() if isinstance(entry, dict)}
        numbers = {key: float(v) for key, v in values.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        spec = robot.params
        if all(k in numbers for k in spec.file_keys):
            drawing = np.array([numbers[k] for k in spec.file_keys]) * (1.0 / spec.si_to_file_factor())
            if not np.all(np.isfinite(drawing)):
                drawing = None
    return q, drawing


def tcp_change(robot: Robot, q: Array, p_from: Array, p_to: Array) -> dict[str, dict[str, float]]:
    """How far the tool moves at ``q`` (n, n_joints) from the model ``p_from`` to ``p_to``: RMS and max, mm (and deg for a pose with orientation)."""
    a, b = robot.forward(q, p_from), robot.forward(q, p_to)
    moved = np.linalg.norm(b.position - a.position, axis=1) * 1e3
    out = {"position_mm": {"rms": float(np.sqrt(np.mean(moved**2))), "max": float(np.max(moved))}}
    if a.rotation is not None and b.rotation is not None:
        from wrenchcal.rotations import rotation_angle

        angle = np.degrees(rotation_angle(np.einsum("nji,njk->nik", a.rotation, b.rotation)))
        out["orientation_deg"] = {"rms": float(np.sqrt(np.mean(angle**2))), "max": float(np.max(angle))}
    return out


def validate_recording(
    robot: Robot,
    params: Array,
    bias: Array,
    recording: Recording,
    *,
    params_path: str | os.PathLike[str] | None = None,
    data_path: str | os.PathLike[str] | None = None,
    calibration_q: Array | None = None,
    p_drawing: Array | None = None,
) -> ValidationResult:
    """Wrench residuals on held-out data: before (nominal, no bias), with the bias alone, and after calibration.

    The mean of each configuration's samples (spikes dropped as in calibration,
    :func:`wrenchcal.calibrate.prepare`) is compared with the model; the median is
    given beside the mean and max because a held-out recording may hold outliers
    of its own.

    Parameters
    ----------
    robot : Robot
    params : ndarray, shape (P,)
        Calibrated parameters, SI.
    bias : ndarray, shape (6,)
        Calibrated sensor bias, N and N·m (zeros if unknown).
    recording : Recording
        The held-out recording.
    params_path, data_path : path, optional
        Where the parameters and the recording came from: their file names go
        into the document (``params``, ``data``; None without), ``data_path``
        into error messages.
    calibration_q : ndarray, shape (m, n_joints), optional
        The calibration's own configurations (``calibration.poses`` of the
        parameter file; read from ``params_path`` when neither this nor
        ``p_drawing`` is given: :func:`calibration_context`): held-out configurations within :data:`SAME_POSE_TOLERANCE`
        of one of them are counted (``holdout_overlap``), since they do not test
        the calibration independently.
    p_drawing : ndarray, shape (P,), optional
        The drawing the calibration started from: the document gets the change
        of the tool's pose from the drawing to the calibration on the held-out
        configurations (``tcp_change``; default nominal).

    Returns
    -------
    ValidationResult

    Raises
    ------
    InputError
        With fewer than 2 configurations, or where the calibrated parameters cannot
        assemble a configuration.
    """
    from wrenchcal import stats
    from wrenchcal.calibrate import prepare

    where = "the recording" if data_path is None else str(data_path)
    if params_path is not None and calibration_q is None and p_drawing is None:
        calibration_q, p_drawing = calibration_context(params_path, robot)
    bias = np.asarray(bias, dtype=float)
    data = prepare(recording, robot)
    if len(data.config_ids) < 2:
        raise InputError(f"{where}: validation needs at least 2 configurations")
    calibrated = robot.forward(data.q, params)
    if not np.all(calibrated.assembled):
        bad = [data.config_ids[k] for k in np.flatnonzero(~calibrated.assembled)]
        raise InputError(f"the calibrated parameters cannot assemble {len(bad)} configuration(s) of {where}: {', '.join(bad[:5])}")
    nominal = robot.forward(data.q).wrench
    rows = {
        "before": data.wrench - nominal,  # nominal model, no bias
        "bias_only": data.wrench - (nominal + bias),  # nominal kinematics with the calibrated bias
        "after": data.wrench - (calibrated.wrench + bias),
    }
    document: dict[str, Any] = {
        "robot": robot.name,
        "params": None if params_path is None else Path(params_path).name,
        "data": None if data_path is None else Path(data_path).name,
        "configurations": len(data.config_ids),
    }
    for key, sl in (("force_N", slice(0, 3)), ("torque_Nm", slice(3, 6))):
        norms = {when: np.linalg.norm(r[:, sl], axis=1) for when, r in rows.items()}
        summaries = {when: stats.error_summary(v) for when, v in norms.items()}
        document[key] = {when: s.as_dict() | {"median": float(np.median(norms[when]))} for when, s in summaries.items()}
        document[key]["improvement_percent"] = stats.improvement_percent(summaries["before"], summaries["after"]).as_dict()
    after = rows["after"]
    document["per_axis_rms_after"] = {c: float(np.sqrt(np.mean(after[:, k] ** 2))) for k, c in enumerate(WRENCH_COLUMNS)}
    document["tcp_change"] = tcp_change(robot, data.q, robot.params.nominal if p_drawing is None else p_drawing, params)
    if calibration_q is not None:
        same = coinciding_poses(robot, data.q, calibration_q)
        document["holdout_overlap"] = {
            "coinciding": int(same.sum()), "of": len(data.config_ids), "config_ids": [data.config_ids[k] for k in np.flatnonzero(same)],
            "tolerance_deg_or_mm": SAME_POSE_TOLERANCE,
        }
    force = document["force_N"]
    return ValidationResult(
        robot=robot.name,
        config_ids=tuple(data.config_ids),
        residuals=rows,
        document=document,
        message=f"{len(data.config_ids)} configurations: mean composed force residual {force['before']['mean']:.4g} N before, {force['after']['mean']:.4g} N after",
    )
