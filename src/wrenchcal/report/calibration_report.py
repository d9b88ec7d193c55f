"""The report of ``wrenchcal calibrate``, built from the files it writes: OUT (JSON), the residual and accuracy CSVs.

The report leads with the verdict, then shows figures (drawn by
:mod:`wrenchcal.report.calibration_figures`) and tables. Everything in it is
computed by :func:`figure_data` and :func:`tool_in_sensor_frame` from the
calibrated parameter file's content and the two tables as they are written, so
every figure can be recomputed from the files alone (``docs/calibration.md``,
"The report").

The tool's centre of gravity is given in one frame, the sensor's:
``c = R_Sᵀ (p_G − p_S)`` with ``R_S = Rx(γ_S) Ry(β_S) Rz(α_S)``; its covariance is
``J Σ Jᵀ``, ``J`` the exact derivative of ``c`` with respect to
``(α_S, β_S, γ_S, x_G, y_G, z_G, x_S, y_S, z_S)`` and ``Σ`` the fit's covariance
of those entries (``calibration.covariance``, file units).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from wrenchcal.report.document import Document

Array = NDArray[np.float64]

#: The wrench columns of the residual table, forces then torques.
FORCE_COLUMNS = ("Fx_N", "Fy_N", "Fz_N")
TORQUE_COLUMNS = ("Tx_Nm", "Ty_Nm", "Tz_Nm")

#: The calibration side files that are figures (key of ``calibration_side_files`` → what it shows).
FIGURES = {
    "figure_before_after": "the predicted error of the drawing and of the calibrated robot",
    "figure_residuals": "the residual of each configuration, before and after",
    "figure_parameters": "the parameter changes with their 95% intervals and the prior",
    "figure_correlation": "the correlation matrix",
    "figure_accuracy": "the predicted accuracy over the workspace",
}

#: The comment line of the residual table (``_residuals.csv``) after the robot's name.
RESIDUAL_TABLE_COMMENT = (
    "residual = measured − calibrated model, mean of each configuration's kept samples; chi2 = Σ (residual/σ)²; "
    "before_residual = measured − the start parameters' model (the drawing) with the calibrated bias"
)

#: The comment line of the accuracy table (``_accuracy.csv``) after the robot's name.
ACCURACY_TABLE_COMMENT = "predicted tool position error after calibration at each configuration of the workspace pools (whole, target), from the parameter covariance, mm"

#: Two-sided 95% quantile of the normal distribution (the CoG interval).
Z_95 = 1.959963984540054

#: The stopping rule of each converged status, in words (the exact test stays in ``calibration.message``).
_STOPPED = {
    "CONVERGED_RESIDUAL": "a further step would have lowered the misfit by less than a part in a trillion",
    "CONVERGED_STEP": "the parameters had stopped moving (the last step was negligibly small)",
    "CONVERGED_GRADIENT": "the misfit no longer slopes in any direction of the parameters",
}

_VERDICT_MEANING = {
    "improves": "The calibrated robot is predicted to be better than its drawing: use the calibrated parameter file.",
    "inconclusive": "The calibrated robot is probably no worse, but the gain is within its own uncertainty: "
    "record more, and more widely tilted, configurations (`wrenchcal plan`) before relying on it.",
    "not_better": "The calibrated robot is not predicted to be better than its drawing: keep the drawing's parameters (exit status 4).",
    "inconsistent": "A plausibility check failed: the model does not explain the data, so no figure below can be trusted; fix the finding first (exit status 4).",
}


def accuracy_columns(predicted: Mapping[str, Array]) -> dict[str, Any]:
    """The predicted-accuracy table (``calibrate``'s ``_accuracy.csv``): one row per configuration of each workspace pool.

    Parameters
    ----------
    predicted : dict of str to ndarray, shape (N,)
        Pool name (``"whole"``, ``"target"``) → predicted RMS position error at each configuration, m
        (:attr:`wrenchcal.calibrate.RecordingCalibration.predicted`).

    Returns
    -------
    dict
        ``workspace`` (the pool name) and ``predicted_position_error_mm``.
    """
    return {
        "workspace": [name for name, values in predicted.items() for _ in range(len(values))],
        "predicted_position_error_mm": np.concatenate([np.asarray(v, dtype=float) * 1e3 for v in predicted.values()]),
    }


def _as_bool(values: Sequence[object] | NDArray[Any]) -> NDArray[np.bool_]:
    """A column of bools, from bools (in memory) or the ``true``/``false`` text of a CSV."""
    array = np.asarray(values)
    if array.dtype.kind == "b":
        return array
    return np.array([str(v).strip().lower() == "true" for v in array.tolist()], dtype=bool)


@dataclass(frozen=True)
class FigureData:
    """What each figure of the report draws, computed from the written files only (:func:`figure_data`).

    Attributes
    ----------
    config_ids : tuple of str, length n
        The configurations, in recording order.
    residual_after, residual_before : dict with ``"force"`` and ``"torque"``, ndarray (n,)
        ``|r|`` of each configuration's residual force (N) and torque (N·m), calibrated model and drawing
        model (``residual_before`` is None when the table has no ``before_residual_*`` columns).
    flagged : ndarray of bool, shape (n,)
    parameter_keys : tuple of str, length k
        File keys of the fitted entries (``calibration.covariance.keys``).
    change, low, high : ndarray, shape (k,)
        (calibrated − drawing) and the 95% interval's bounds minus the drawing, each over the entry's prior σ.
    informed : ndarray of bool, shape (k,)
        In ``calibration.prior.informed_by_data``.
    correlation : ndarray, shape (k, k)
        ``Σ_ij / sqrt(Σ_ii Σ_jj)`` of ``calibration.covariance.matrix``.
    accuracy_mm : dict of str to ndarray
        Workspace → predicted position error per configuration, mm (the accuracy table).
    quantity_labels, quantity_units : tuple of str
        The verdict's quantities (``position``, ``orientation`` or ``force``, ``torque``) and their units.
    drawing_rms, calibrated_rms, tolerance_rms : ndarray, shape (q,)
        Their predicted RMS over the target workspace: drawing, calibrated, what the tolerances allow.
    """

    config_ids: tuple[str, ...]
    residual_after: dict[str, Array]
    residual_before: dict[str, Array] | None
    flagged: NDArray[np.bool_]
    parameter_keys: tuple[str, ...]
    change: Array
    low: Array
    high: Array
    informed: NDArray[np.bool_]
    correlation: Array
    accuracy_mm: dict[str, Array]
    quantity_labels: tuple[str, ...] = field(default=())
    quantity_units: tuple[str, ...] = field(default=())
    drawing_rms: Array = field(default_factory=lambda: np.zeros(0))
    calibrated_rms: Array = field(default_factory=lambda: np.zeros(0))
    tolerance_rms: Array = field(default_factory=lambda: np.zeros(0))


def entry_value(document: Mapping[str, Any], key: str) -> float:
    """The calibrated value of a file key: a robot parameter (``parameters``) or a bias (``bias_Fx_N`` → ``sensor_bias.Fx_N``)."""
    if key in document["parameters"]:
        return float(document["parameters"][key])
    return float(document["sensor_bias"][key.removeprefix("bias_")])


def _norms(columns: Mapping[str, Any], prefix: str) -> dict[str, Array]:
    return {
        group: np.sqrt(sum(np.asarray(columns[prefix + c], dtype=float) ** 2 for c in names))
        for group, names in (("force", FORCE_COLUMNS), ("torque", TORQUE_COLUMNS))
    }


def figure_data(document: Mapping[str, Any], residuals: Mapping[str, Any], accuracy: Mapping[str, Any]) -> FigureData:
    """The data of every figure, from the calibrated parameter file and the residual and accuracy tables.

    Parameters
    ----------
    document : dict
        The calibrated parameter file (``calibrate --out``), as JSON.
    residuals : dict of column → values
        The residual table (:meth:`wrenchcal.calibrate.RecordingCalibration.residual_columns`, or the CSV read back).
    accuracy : dict of column → values
        The accuracy table (:func:`accuracy_columns`, or the CSV read back).
    """
    cal = document["calibration"]
    keys = tuple(cal["covariance"]["keys"])
    prior = cal["prior"]["parameters"]
    drawing = np.array([prior[k]["drawing"] for k in keys])
    sigma = np.array([prior[k]["prior_sigma"] for k in keys])
    value = np.array([entry_value(document, k) for k in keys])
    bounds = np.array([document["intervals_95"][k] for k in keys]).reshape(len(keys), 2)
    covariance = np.array(cal["covariance"]["matrix"], dtype=float).reshape(len(keys), len(keys))
    sd = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    scale = np.where(sd > 0, sd, 1.0)
    correlation = covariance / np.outer(scale, scale)
    informed = set(cal["prior"]["informed_by_data"])
    workspaces = [str(w) for w in accuracy["workspace"]]
    errors = np.asarray(accuracy["predicted_position_error_mm"], dtype=float)
    quantities = cal.get("verdict_details", {}).get("quantities", {})
    units = tuple(next(k.removeprefix("drawing_rms_") for k in q if k.startswith("drawing_rms_")) for q in quantities.values())
    has_before = all("before_residual_" + c in residuals for c in FORCE_COLUMNS + TORQUE_COLUMNS)
    return FigureData(
        config_ids=tuple(str(c) for c in residuals["config_id"]),
        residual_after=_norms(residuals, "residual_"),
        residual_before=_norms(residuals, "before_residual_") if has_before else None,
        flagged=_as_bool(residuals["flagged"]),
        parameter_keys=keys,
        change=(value - drawing) / sigma,
        low=(bounds[:, 0] - drawing) / sigma,
        high=(bounds[:, 1] - drawing) / sigma,
        informed=np.array([k in informed for k in keys], dtype=bool),
        correlation=correlation,
        accuracy_mm={name: errors[[w == name for w in workspaces]] for name in dict.fromkeys(workspaces)},
        quantity_labels=tuple(quantities),
        quantity_units=units,
        drawing_rms=np.array([q[f"drawing_rms_{u}"] for q, u in zip(quantities.values(), units)]),
        calibrated_rms=np.array([q[f"calibrated_rms_{u}"] for q, u in zip(quantities.values(), units)]),
        tolerance_rms=np.array([q[f"tolerance_rms_{u}"] for q, u in zip(quantities.values(), units)]),
    )


#: The entries the sensor-frame CoG depends on (file keys), in the order of :func:`tool_in_sensor_frame`'s Jacobian.
COG_KEYS = ("alphaS_deg", "betaS_deg", "gammaS_deg", "xG_mm", "yG_mm", "zG_mm", "xS_mm", "yS_mm", "zS_mm")


def tool_in_sensor_frame(document: Mapping[str, Any]) -> tuple[Array, Array]:
    """The tool's centre of gravity in the sensor frame and its covariance, from the calibrated parameter file.

    Returns
    -------
    cog_mm : ndarray, shape (3,)
        ``R_Sᵀ (p_G − p_S)``, mm (equal to ``calibration.tool.cog_sensor_frame_mm``).
    covariance_mm2 : ndarray, shape (3, 3)
        ``J Σ Jᵀ``, mm²; entries that were not fitted count as exact.
    """
    from wrenchcal.rotations import euler_xyz_with_derivatives

    p = document["parameters"]
    angles = [math.radians(p[k]) for k in COG_KEYS[:3]]
    rotation, *d_rotation = euler_xyz_with_derivatives(*angles)
    lever = np.array([p["xG_mm"] - p["xS_mm"], p["yG_mm"] - p["yS_mm"], p["zG_mm"] - p["zS_mm"]])
    jacobian = np.zeros((3, len(COG_KEYS)))
    for k, d in enumerate(d_rotation):
        jacobian[:, k] = d.T @ lever * math.pi / 180.0  # per degree
    jacobian[:, 3:6] = rotation.T
    jacobian[:, 6:9] = -rotation.T
    cov = document["calibration"]["covariance"]
    keys = list(cov["keys"])
    matrix = np.array(cov["matrix"], dtype=float).reshape(len(keys), len(keys))
    fitted = [k for k, key in enumerate(COG_KEYS) if key in keys]
    index = [keys.index(COG_KEYS[k]) for k in fitted]
    sub = jacobian[:, fitted]
    return rotation.T @ lever, sub @ matrix[np.ix_(index, index)] @ sub.T


def _digits(sigma: float) -> int:
    """Decimals that show ``sigma`` with two significant digits (0 … 7)."""
    if not math.isfinite(sigma) or sigma <= 0:
        return 4
    return int(min(7, max(0, 1 - math.floor(math.log10(sigma)))))


def _fmt(value: float, decimals: int) -> str:
    return f"{value:.{decimals}f}"


def plain_stop(status: str, iterations: int) -> str:
    """One sentence on how the fit stopped, without solver jargon (the exact test is ``calibration.message``)."""
    why = _STOPPED.get(status)
    if why is None:
        return f"The fit stopped with status {status} after {iterations} iterations (details in `calibration.message`)."
    return f"The fit converged after {iterations} iterations: it stopped because {why} (the exact test is `calibration.message` in the JSON)."


def render_figures(data: FigureData) -> dict[str, bytes]:
    """Every figure of the report as PNG bytes, keyed as :data:`FIGURES` (figures without data are left out)."""
    from wrenchcal.report import calibration_figures as figures

    out = {}
    if data.quantity_labels:
        out["figure_before_after"] = figures.before_after(data.quantity_labels, data.drawing_rms, data.calibrated_rms, data.tolerance_rms, data.quantity_units)
    out["figure_residuals"] = figures.residuals(data.config_ids, data.residual_after, data.residual_before, data.flagged)
    out["figure_parameters"] = figures.parameter_changes(data.parameter_keys, data.change, data.low, data.high, data.informed)
    out["figure_correlation"] = figures.correlation(data.parameter_keys, data.correlation)
    if data.accuracy_mm:
        out["figure_accuracy"] = figures.predicted_accuracy({f"{name} workspace": v for name, v in data.accuracy_mm.items()})
    return out


def build_calibration_document(
    document: Mapping[str, Any],
    residual_file: str,
    residuals: Mapping[str, Any] | None = None,
    accuracy: Mapping[str, Any] | None = None,
    figure_paths: Mapping[str, Path] | None = None,
    accuracy_file: str | None = None,
) -> Document:
    """The calibration report (Markdown/HTML) of one calibrated parameter file.

    Parameters
    ----------
    document : dict
        The calibrated parameter file (``calibrate --out``), as JSON.
    residual_file : str
        Name of the residual table the report links.
    residuals, accuracy : dict of column → values, optional
        The residual and accuracy tables; with ``figure_paths``, the figures are drawn.
    figure_paths : dict of str to Path, optional
        Where each figure (:data:`FIGURES` keys) is written: the PNG is written
        atomically (:func:`wrenchcal.io.atomic_write`) and embedded in the HTML.
    accuracy_file : str, optional
        Name of the accuracy table the report links.
    """
    from wrenchcal.io import atomic_write

    cal = document["calibration"]
    doc = Document(f"wrenchcal calibration — {document['robot']}")
    pngs: dict[str, bytes] = {}
    if figure_paths is not None and residuals is not None and accuracy is not None:
        pngs = render_figures(figure_data(document, residuals, accuracy))
        for key, png in pngs.items():
            with atomic_write(figure_paths[key], "wb") as stream:
                stream.write(png)

    def figure(key: str, caption: str) -> None:
        if key in pngs and figure_paths is not None:
            doc.figure(figure_paths[key], caption, data=pngs[key])

    verdict = cal.get("verdict")
    if verdict is not None:
        doc.heading(f"Verdict: {verdict}")
        doc.paragraph(f"**{cal['verdict_reason'][:1].upper()}{cal['verdict_reason'][1:]}.** {_VERDICT_MEANING.get(verdict, '')}")
        quantities = cal["verdict_details"]["quantities"]
        rows = []
        for name, q in quantities.items():
            unit = next(k.removeprefix("drawing_rms_") for k in q if k.startswith("drawing_rms_"))
            rows.append([f"{name} ({unit})", f"{q[f'drawing_rms_{unit}']:.3g}", f"{q[f'calibrated_rms_{unit}']:.3g}", f"{q[f'tolerance_rms_{unit}']:.3g}", f"{100 * q['probability_improved']:.1f}%", q["status"]])
        doc.table(
            ["quantity", "drawing, RMS", "calibrated, RMS", "tolerances allow, RMS", "probability better", "status"],
            rows,
            caption=f"Predicted error over {cal['verdict_details']['target_configurations']} configurations of the target workspace; "
            f"'improves' needs a probability of at least {100 * cal['verdict_details']['improves_probability']:.0f}%.",
        )
        figure("figure_before_after", "Predicted RMS error of the drawing and of the calibrated robot (for a serial arm: position and orientation); dashed: what the tolerances allow.")
        findings = cal.get("plausibility", [])
        doc.heading("Plausibility checks", 3)
        if findings:
            doc.table(["check", "columns", "severity", "finding"], [[f["check"], ", ".join(f["columns"]) or "–", f["severity"], f["message"]] for f in findings])
        else:
            doc.paragraph("Every plausibility check passed (frozen or dead channels, mass and lever arm against the forces and torques, residuals against the weight, share of flagged configurations).")

    doc.heading("Residuals")
    flagged = cal["flagged"]
    doc.paragraph(
        f"`{cal['data']}`: {cal['configurations']} configurations, {cal['samples']} samples ({cal['samples_dropped']} dropped as spikes); "
        f"{cal['configurations_used']} configurations used in the fit; flagged as outliers and left out: {', '.join(flagged) or 'none'}."
    )
    figure(
        "figure_residuals",
        "Composed residual force and torque of each configuration's mean wrench. Grey: the drawing's model with the calibrated bias "
        f"(`before_residual_*` in `{residual_file}`); blue: the calibrated model (`residual_*`); red band and cross: flagged.",
    )

    doc.heading("Tool and sensor")
    tool = cal["tool"]
    cog, cog_cov = tool_in_sensor_frame(document)
    cog_se = np.sqrt(np.clip(np.diag(cog_cov), 0.0, None))
    mass_se = tool["mass_standard_error_kg"]
    rows = [["mass (kg)", _fmt(tool["mass_kg"], _digits(mass_se)), f"{mass_se:.2g}", f"[{_fmt(tool['mass_kg'] - Z_95 * mass_se, _digits(mass_se))}, {_fmt(tool['mass_kg'] + Z_95 * mass_se, _digits(mass_se))}]"]]
    for axis, value, se in zip("xyz", cog, cog_se):
        d = _digits(float(se))
        rows.append([f"centre of gravity {axis}, sensor frame (mm)", _fmt(float(value), d), f"{se:.2g}", f"[{_fmt(float(value - Z_95 * se), d)}, {_fmt(float(value + Z_95 * se), d)}]"])
    for key, value in document["sensor_bias"].items():
        se = document["sensor_bias_standard_errors"][key]
        d = _digits(se)
        rows.append([f"sensor bias {key}", _fmt(value, d), f"{se:.2g}", f"[{_fmt(value - Z_95 * se, d)}, {_fmt(value + Z_95 * se, d)}]"])
    doc.table(["quantity", "value", "standard error", "95% interval"], rows)
    doc.paragraph(
        "The centre of gravity is given in one frame, the sensor's: `R_Sᵀ (p_G − p_S)`, with its interval propagated from the fit's covariance "
        "(`calibration.covariance`). The wrench sees the lever arm only as this difference, so the parameters `xG_mm, yG_mm, zG_mm` of the table "
        "below (the CoG in the wrist frame, beside the sensor's position `xS_mm, yS_mm, zS_mm` that keeps its drawing value) are a different frame and "
        "carry the sensor position's uncertainty: read the tool from this table."
    )

    doc.heading("Parameters")
    figure(
        "figure_parameters",
        "Change of every fitted entry from its drawing value, in units of its prior σ, with its 95% interval; shaded: the prior's 95% band. "
        "An interval much narrower than the band: the data informed the entry.",
    )
    doc.paragraph(_what_gravity_sees(cal))
    identified, kept = _parameter_rows(document)
    header = ["parameter", "drawing", "calibrated", "change", "95% interval", "prior σ", "posterior σ", "informed by the data"]
    doc.table(header, identified, caption="Identified: the recording determines these on its own. Units as in the key (mm, deg, kg, N, N·m); the bias's drawing value is 0.")
    if kept:
        doc.table(
            header + ["why not identified"], kept,
            caption="Not identified by the recording: with the prior they move only where the prior allows (posterior σ near the prior σ); without it (`--no-prior`) they keep the drawing value.",
        )
    figure("figure_correlation", "Correlation matrix of the fitted entries (posterior, `calibration.covariance`): dark red or blue pairs are told apart poorly.")
    doc.table(["parameter", "parameter", "correlation"], [[a, b, f"{r:+.3f}"] for a, b, r in cal["strongest_correlations"]], caption="The strongest correlations.")

    doc.heading("Predicted position accuracy")
    pred = cal["predicted_position_rms_mm"]
    doc.paragraph(
        f"First-order RMS position error implied by the parameter covariance: whole workspace {pred['whole']['rms']:.3f} mm RMS "
        f"(largest at one configuration {pred['whole']['max']:.3f} mm); target workspace {pred['target']['rms']:.3f} mm RMS (largest "
        f"{pred['target']['max']:.3f} mm). Parameters the wrench cannot see at all (base position, tool frame, …) are not in this figure: "
        "they keep the drawing's error."
        + (f" Per configuration: `{accuracy_file}`." if accuracy_file else "")
    )
    figure("figure_accuracy", "Predicted tool position error at each configuration of the whole and the target workspace (the robot's pools, `--seed`); dashed: RMS.")

    doc.heading("Fit")
    doc.paragraph(
        f"{plain_stop(cal['status'], cal['iterations'])} Reduced χ² {cal['reduced_chi2']:.3f} (near 1 when the noise model holds); "
        f"the noise was inflated for errors between configurations by ×{cal['noise_inflation']['force']:.2f} (forces) and "
        f"×{cal['noise_inflation']['torque']:.2f} (torques). Noise of one sample per axis (Fx, Fy, Fz N; Tx, Ty, Tz N·m): "
        + ", ".join(f"{v:.3g}" for v in cal["noise_sigma_per_sample"])
        + f". {'The fit is maximum a posteriori with the robot tolerances as prior' if cal.get('prior', {}).get('used') else 'Plain least squares (no prior)'}; "
        f"the data determine about {cal.get('effective_parameters', float('nan')):.1f} parameters."
    )
    doc.paragraph(
        f"Residuals per configuration: `{residual_file}`"
        + (f"; predicted accuracy per configuration: `{accuracy_file}`" if accuracy_file else "")
        + ". Every other number of this report is in the calibrated parameter file (JSON, `calibration`)."
    )
    if figure_paths is None:
        doc.paragraph(
            "This report was written without its figures (`calibrate --no-figures`). They are drawn from the parameter file and the two tables by "
            "`wrenchcal.report.calibration_report.render_figures(figure_data(document, residuals, accuracy))`, or by running `calibrate` again without the option."
        )
    return doc


def _what_gravity_sees(cal: Mapping[str, Any]) -> str:
    """The paragraph on what a gravity wrench can identify, with this calibration's counts."""
    identified = len(cal["identified"])
    kept = len(cal.get("not_identified", {}))
    return (
        "What gravity can see: the wrench depends on the robot only through the direction of gravity in the sensor frame, so it sees "
        "orientation only. Translations (base position, tool offsets, prismatic offsets), the heading about gravity (a rotation about the vertical) "
        "and the individual offsets of parallel joints (only their sum turns the tool) stay invisible; the payload (mass and centre of gravity), "
        "the sensor bias, the mounting tilt, link twists and wrist offsets are identified precisely. "
        f"This recording identifies {identified} entries; {kept} are not identified, each with its reason below."
    )


def _parameter_rows(document: Mapping[str, Any]) -> tuple[list[list[str]], list[list[str]]]:
    """Rows of every entry of ``(p, bias)``: identified ones, and the others with why they are not identified."""
    cal = document["calibration"]
    prior = cal["prior"]["parameters"]
    informed = set(cal["prior"]["informed_by_data"])
    identified = set(cal["identified"])
    reasons = cal.get("not_identified", {})
    intervals = document["intervals_95"]
    rows_identified, rows_kept = [], []
    for key, entry in prior.items():
        value = entry_value(document, key)
        d = _digits(min(entry["posterior_sigma"], entry["prior_sigma"]))
        interval = f"[{_fmt(intervals[key][0], d)}, {_fmt(intervals[key][1], d)}]" if key in intervals else "– (not fitted)"
        row = [
            key, _fmt(entry["drawing"], d), _fmt(value, d), _fmt(value - entry["drawing"], d), interval,
            f"{entry['prior_sigma']:.2g}", f"{entry['posterior_sigma']:.2g}", "yes" if key in informed else "no",
        ]
        if key in identified:
            rows_identified.append(row)
        else:
            rows_kept.append(row + [reasons.get(key, "not fitted")])
    return rows_identified, rows_kept
