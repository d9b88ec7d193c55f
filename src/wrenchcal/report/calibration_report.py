"""The short report of ``wrenchcal calibrate``, built from the calibrated parameter file's content."""

from __future__ import annotations

from wrenchcal.report.document import Document


def build_calibration_document(document: dict, residual_file: str) -> Document:
    """Markdown/HTML report of one calibration (``document`` = the calibrated JSON)."""
    cal = document["calibration"]
    doc = Document(f"wrenchcal calibration — {document['robot']}")
    doc.heading("Fit")
    doc.paragraph(
        f"Data: `{cal['data']}`: {cal['configurations']} configurations, {cal['samples']} samples "
        f"({cal['samples_dropped']} dropped as spikes). {cal['configurations_used']} configurations used; "
        f"flagged as outliers: {', '.join(cal['flagged']) or 'none'}. Status: {cal['status']} ({cal['message']}), "
        f"{cal['iterations']} iterations; reduced χ² {cal['reduced_chi2']:.3f} (near 1 when the noise model holds). "
        f"Noise inflated for errors between configurations by ×{cal['noise_inflation']['force']:.2f} (forces), "
        f"×{cal['noise_inflation']['torque']:.2f} (torques)."
    )
    doc.paragraph(
        "Noise of one sample per axis (Fx, Fy, Fz N; Tx, Ty, Tz N·m): " + ", ".join(f"{v:.4g}" for v in cal["noise_sigma_per_sample"]) + "."
    )
    doc.heading("Tool and sensor")
    tool = cal["tool"]
    doc.table(
        ["quantity", "value", "standard error"],
        [["mass (kg)", f"{tool['mass_kg']:.5f}", f"{tool['mass_standard_error_kg']:.2g}"]]
        + [[f"centre of gravity {axis}, sensor frame (mm)", f"{v:.3f}", "–"] for axis, v in zip("xyz", tool["cog_sensor_frame_mm"])]
        + [[f"bias {key}", f"{value:.5f}", f"{document['sensor_bias_standard_errors'][key]:.2g}"] for key, value in document["sensor_bias"].items()],
    )
    doc.heading("Identified parameters")
    rows = []
    for key, (low, high) in document["intervals_95"].items():
        value = document["parameters"].get(key, document["sensor_bias"].get(key.removeprefix("bias_")))
        se = document["standard_errors"].get(key, document["sensor_bias_standard_errors"].get(key.removeprefix("bias_")))
        rows.append([key, f"{value:.5f}", f"{se:.3g}", f"[{low:.5f}, {high:.5f}]"])
    doc.table(["parameter", "value", "standard error", "95% interval"], rows, caption="Units as in the key (mm, deg, kg, N, N·m).")
    doc.table(["parameter", "parameter", "correlation"], [[a, b, f"{r:+.3f}"] for a, b, r in cal["strongest_correlations"]], caption="The strongest correlations.")
    doc.heading("Predicted position accuracy")
    pred = cal["predicted_position_rms_mm"]
    doc.paragraph(
        f"First-order RMS position error implied by the parameter covariance, over the robot's workspace pools: whole workspace "
        f"{pred['whole']['rms']:.3f} mm RMS (largest at one configuration {pred['whole']['max']:.3f}); target workspace {pred['target']['rms']:.3f} mm "
        f"RMS (largest {pred['target']['max']:.3f}). Parameters the wrench cannot see (base position, tool frame, …) keep their drawing "
        "values and are not in this figure."
    )
    doc.paragraph(f"Residuals per configuration: `{residual_file}`.")
    return doc
