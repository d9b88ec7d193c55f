"""``wrenchcal reproduce --robot ARM``: the arm study's files — data, figures, report.

Writes into the output folder (all named in ``results.json`` under ``files``):

* ``results.json`` — every number of the report (``"format": "wrenchcal-arm-study/1"``,
  keys described in ``docs/arm_study.md``, schema ``docs/arm_study_schema.json``);
  no wall-clock times, so the same seed gives the same bytes;
* ``report.md`` and a self-contained ``report.html`` (figures embedded);
* ``robots.csv`` — one row per Monte Carlo robot, unit-suffixed columns: every
  Monte Carlo figure of the report is a mean, RMS, median, extreme or share of a
  column of this file;
* ``sensor_matrix.csv`` — one row per calibration-matrix error level;
* ``identifiability.csv`` — every parameter of the augmented model, identifiable
  or not, with the reason;
* ``parameters.csv`` — actual, calibrated and floor parameters of every robot
  (file units, the unit in the key);
* ``errors_target_robot1.csv`` — robot 1's errors at every configuration of Ω_t;
* ``chosen_O1.csv`` (the calibration poses, with their row in Ω),
  ``chosen_I_orient.csv`` and ``chosen_I.csv`` (the task indices' poses, when
  compared) and ``pool_target.csv`` (Ω_t);
* ``fig_robots.png`` (from ``robots.csv``), ``fig_sensor_matrix.png`` (from
  ``sensor_matrix.csv``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from wrenchcal import __version__, stats
from wrenchcal.arm_study import INDEPENDENT_RANK, ArmStudy, PoseErrors, RobotResult, cog_in_sensor_frame
from wrenchcal.calibrate import BIAS_NAMES
from wrenchcal.io import json_safe, write_json, write_table
from wrenchcal.report.document import Document
from wrenchcal.robots.base import POSITION_COLUMNS
from wrenchcal.robots.core import MASS, MOUNTING_ROTATION, SENSOR_ROTATION
from wrenchcal.workspace import JointBoxWorkspace

ARM_RESULTS_FORMAT = "wrenchcal-arm-study/1"
MM = 1e3
DEG = 180.0 / math.pi

#: What an independent study found for the UR5e, 60 poses, ATI Mini45-like noise.
INDEPENDENT_UR5E = {
    "payload_mass_g": 0.1,
    "payload_cog_mm": 0.01,
    "orientation_before_deg": 0.089,
    "orientation_after_deg": 0.031,
    "position_before_mm": 0.67,
    "position_after_mm": 0.52,
    "position_worse_share": 0.14,
    "sensor_matrix_threshold_percent": 0.1,
}

#: The statement the report checks against its own numbers.
SENSOR_MATRIX_CLAIM = (
    "an error of the sensor's own calibration matrix above about 0.1 % is absorbed as mounting or makes orientation worse"
)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _spread(values: list[float] | np.ndarray) -> dict:
    v = np.asarray(values, dtype=float)
    return {"mean": float(v.mean()), "rms": _rms(v), "median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def _signed(values: list[float] | np.ndarray) -> dict:
    v = np.asarray(values, dtype=float)
    return {"mean": float(v.mean()), "rms": _rms(v), "max_abs": float(np.max(np.abs(v)))}


def _robot_row(study: ArmStudy, k: int, res: RobotResult) -> dict:
    """One row of ``robots.csv``: per-robot RMS over Ω_t (orientation deg, position mm), payload and bias errors."""
    robot = study.robot
    cal = res.calibration
    out = cal.outcome
    index = robot.params.index
    m = index[MASS]
    n_params = len(robot.params)
    row: dict = {"robot": k + 1, "status": out.result.status.name, "converged": bool(out.result.success), "flagged_poses": int(out.flagged.sum())}
    for label, errs in (("before", res.before), ("after", res.after), ("floor", res.floor), ("correctable", res.correctable), ("estimation", res.estimation)):
        row[f"orientation_{label}_rms_deg"] = _rms(errs.orientation) * DEG
        row[f"orientation_no_heading_{label}_rms_deg"] = _rms(errs.orientation_no_heading) * DEG
        row[f"position_{label}_rms_mm"] = _rms(errs.position) * MM
    row["orientation_predicted_rms_deg"] = _rms(res.predicted["orientation_estimator"]) * DEG
    row["orientation_crb_rms_deg"] = _rms(res.predicted["orientation_crb"]) * DEG
    row["position_predicted_rms_mm"] = _rms(res.predicted["position_estimator"]) * MM
    row["position_crb_rms_mm"] = _rms(res.predicted["position_crb"]) * MM
    row["mass_actual_kg"] = float(cal.p_actual[m])
    row["mass_error_before_g"] = float(robot.params.nominal[m] - cal.p_actual[m]) * MM
    row["mass_error_after_g"] = float(out.p[m] - cal.p_actual[m]) * MM
    free = list(out.free)
    crb_sd = np.sqrt(np.diag(res.crb_covariance))
    row["mass_crb_sd_g"] = float(crb_sd[free.index(m)]) * MM if m in free else float("nan")
    cog_actual = cog_in_sensor_frame(robot, cal.p_actual)
    for when, p in (("before", robot.params.nominal), ("after", out.p)):
        err = (cog_in_sensor_frame(robot, p) - cog_actual) * MM
        for axis, value in zip("xyz", err):
            row[f"cog_error_{when}_{axis}_mm"] = float(value)
        row[f"cog_error_{when}_mm"] = float(np.linalg.norm(err))
    up_actual = -robot.core.frames(cal.p_actual).gravity_base
    up_actual = up_actual / np.linalg.norm(up_actual)
    for when, p in (("before", robot.params.nominal), ("after", out.p)):
        up = -robot.core.frames(p).gravity_base
        up = up / np.linalg.norm(up)
        row[f"tilt_error_{when}_deg"] = math.atan2(float(np.linalg.norm(np.cross(up, up_actual))), float(up @ up_actual)) * DEG
    bias_free = [free.index(n_params + j) for j in range(6)]
    for when, bias in (("before", np.zeros(6)), ("after", out.bias)):
        err = bias - cal.bias_actual
        row[f"bias_force_error_{when}_N"] = float(np.linalg.norm(err[:3]))
        row[f"bias_torque_error_{when}_Nm"] = float(np.linalg.norm(err[3:]))
    row["bias_force_crb_sd_N"] = float(np.sqrt(np.sum(crb_sd[bias_free[:3]] ** 2)))
    row["bias_torque_crb_sd_Nm"] = float(np.sqrt(np.sum(crb_sd[bias_free[3:]] ** 2)))
    row["orientation_worse"] = bool(row["orientation_after_rms_deg"] > row["orientation_before_rms_deg"])
    row["orientation_no_heading_worse"] = bool(row["orientation_no_heading_after_rms_deg"] > row["orientation_no_heading_before_rms_deg"])
    row["position_worse"] = bool(row["position_after_rms_mm"] > row["position_before_rms_mm"])
    row["noise_inflation_force"] = float(out.inflation[0])
    row["noise_inflation_torque"] = float(out.inflation[1])
    dof = max(int(out.used.sum()) * 6 - len(out.free), 1)
    row["reduced_chi2"] = float(out.result.cost / dof)
    return row


def _sensor_rows(study: ArmStudy) -> list[dict]:
    robot = study.robot
    index = robot.params.index
    before = study.robots[0].before
    rows = []
    for run in study.sensor_matrix:
        res = run.result
        out = res.calibration.outcome
        actual = res.calibration.p_actual
        dof = max(int(out.used.sum()) * 6 - len(out.free), 1)
        row = {
            "epsilon_percent": run.epsilon * 100.0,
            "orientation_before_rms_deg": _rms(before.orientation) * DEG,
            "orientation_after_rms_deg": _rms(res.after.orientation) * DEG,
            "orientation_no_heading_after_rms_deg": _rms(res.after.orientation_no_heading) * DEG,
            "orientation_estimation_rms_deg": _rms(res.estimation.orientation) * DEG,
            "position_after_rms_mm": _rms(res.after.position) * MM,
            "mass_error_after_g": float(out.p[index[MASS]] - actual[index[MASS]]) * MM,
        }
        for name in MOUNTING_ROTATION[1:] + SENSOR_ROTATION[1:]:
            row[f"{name}_change_deg"] = float(out.p[index[name]] - actual[index[name]]) * DEG
        row["noise_inflation_force"] = float(out.inflation[0])
        row["noise_inflation_torque"] = float(out.inflation[1])
        row["reduced_chi2"] = float(out.result.cost / dof)
        row["flagged_poses"] = int(out.flagged.sum())
        rows.append(row)
    return rows


def _columns(rows: list[dict]) -> dict:
    return {key: [row[key] for row in rows] for key in rows[0]}


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _f(value: float | None, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:.{digits}f}"


def _pct(value: float) -> str:
    return f"{100.0 * value:.0f} %"


def _results(study: ArmStudy, command: str, robot_source: str, files: dict, rows: list[dict], sensor_rows: list[dict]) -> dict:
    robot, settings, analysis = study.robot, study.settings, study.analysis
    spec = robot.params
    keys = spec.file_keys + BIAS_NAMES
    ident = analysis.identifiability
    total = len(analysis.names)
    independent = INDEPENDENT_RANK.get(robot.name)
    col = _columns(rows)
    k = len(rows)

    def summary(prefix: str, unit: str) -> dict:
        labels = ("before", "after", "floor", "correctable", "estimation")
        out = {label: _spread(col[f"{prefix}_{label}_rms_{unit}"]) for label in labels}
        if not prefix.endswith("no_heading"):
            out["predicted_estimator"] = _spread(col[f"{prefix.split('_')[0]}_predicted_rms_{unit}"])
            out["predicted_crb"] = _spread(col[f"{prefix.split('_')[0]}_crb_rms_{unit}"])
        return out

    orientation = summary("orientation", "deg")
    position = summary("position", "mm")
    share = {
        "orientation": float(np.mean(col["orientation_worse"])),
        "orientation_no_heading": float(np.mean(col["orientation_no_heading_worse"])),
        "position": float(np.mean(col["position_worse"])),
    }
    payload: dict[str, Any] = {
        "mass_g": {"before": _signed(col["mass_error_before_g"]), "after": _signed(col["mass_error_after_g"]), "crb_sd_mean": float(np.mean(col["mass_crb_sd_g"]))},
        "cog_mm": {
            "before": _spread(col["cog_error_before_mm"]),
            "after": _spread(col["cog_error_after_mm"]),
            "after_per_axis": {axis: _signed(col[f"cog_error_after_{axis}_mm"]) for axis in "xyz"},
        },
    }
    tilt = {"before": _spread(col["tilt_error_before_deg"]), "after": _spread(col["tilt_error_after_deg"])}
    bias = {
        "force_N": {"before": _spread(col["bias_force_error_before_N"]), "after": _spread(col["bias_force_error_after_N"]), "crb_sd_mean": float(np.mean(col["bias_force_crb_sd_N"]))},
        "torque_Nm": {"before": _spread(col["bias_torque_error_before_Nm"]), "after": _spread(col["bias_torque_error_after_Nm"]), "crb_sd_mean": float(np.mean(col["bias_torque_crb_sd_Nm"]))},
    }
    sensor = _sensor_verdict(sensor_rows)
    ws = robot.workspace
    if not isinstance(ws, JointBoxWorkspace):
        raise TypeError(f"the arm report needs a joint-box workspace, {robot.name} has {type(ws).__name__}")
    to_file = robot.joints.to_si
    ours = {
        "payload_mass_g": payload["mass_g"]["after"]["rms"],
        "payload_cog_mm": payload["cog_mm"]["after"]["rms"],
        "orientation_before_deg": orientation["before"]["mean"],
        "orientation_after_deg": orientation["after"]["mean"],
        "position_before_mm": position["before"]["mean"],
        "position_after_mm": position["after"]["mean"],
        "position_worse_share": share["position"],
        "sensor_matrix_threshold_percent": sensor["first_level_losing_the_gain_percent"],
    }
    return {
        "format": ARM_RESULTS_FORMAT,
        "wrenchcal_version": __version__,
        "robot": robot.name,
        "robot_source": robot_source,
        "seed": settings.seed,
        "command": command,
        "settings": {
            "quick": settings.quick,
            "pool_size": len(study.whole),
            "target_size": len(study.target),
            "poses": settings.n_poses,
            "selection_index": "O1",
            "task_indices": list(settings.task_indices),
            "robots": settings.robots,
            "samples_per_pose": settings.samples,
            "noise_sigma_per_sample": {"force_N": settings.sigma_force, "torque_Nm": settings.sigma_torque},
            "spike_fraction": settings.spike_fraction,
            "pulled_poses": settings.pulled_configurations,
            "tolerances": {
                "length_sigma_mm": settings.tolerances.length_sigma * MM,
                "angle_sigma_deg": settings.tolerances.angle_sigma * DEG,
                "mass_relative_half_width": settings.tolerances.mass_relative,
                "cog_half_width_mm": settings.tolerances.cog_half_width * MM,
                "bias_force_half_width_N": settings.tolerances.bias_force,
                "bias_torque_half_width_Nm": settings.tolerances.bias_torque,
                "perturbed": "every kinematic parameter, the mounting angles and the sensor-rotation angles (normal); tool mass and CoG (uniform); bias (uniform)",
            },
            "sensor_matrix_levels_percent": [level * 100.0 for level in settings.sensor_matrix_levels],
        },
        "files": files,
        "workspace": {
            "joint_box": {c: [float(lo / f), float(hi / f)] for c, lo, hi, f in zip(robot.joints.columns, ws.lower, ws.upper, to_file)},
            "min_height_mm": float(ws.min_height) * MM,
            "tcp_sensor_frame_mm": [float(v) * MM for v in robot.core.tcp],
        },
        "identifiability": {
            "parameters": total,
            "rank": ident.rank,
            "rank_text": f"{ident.rank} of {total}",
            "independent_study": None if independent is None else {"rank": independent[0], "parameters": independent[1], "agrees": (ident.rank, total) == independent},
            "identifiable": [keys[j] for j in ident.identifiable],
            "eliminated": [
                {"name": e.name, "key": keys[e.index], "reason": analysis.reasons[e.name], "analysis": e.reason, "condition_after": _finite(e.condition_after)}
                for e in ident.eliminated
            ],
            "condition_before": _finite(ident.condition_before),
            "condition_after": _finite(ident.condition_after),
        },
        "selection": {
            "index": "O1",
            "poses": len(study.chosen),
            "final_indices": study.selection_indices,
            "history": [float(v) for v in study.selection_history],
            "chosen_pool_rows": [int(v) for v in study.chosen],
        },
        "monte_carlo": {
            "robots": k,
            "converged": int(sum(col["converged"])),
            "statistic": "per robot: RMS over the target pool; then mean, rms, median, min, max over the robots",
            "orientation_deg": orientation,
            "orientation_no_heading_deg": summary("orientation_no_heading", "deg"),
            "position_mm": position,
            "share_worse": share,
            "share_floor_above_before": float(np.mean(np.array(col["position_floor_rms_mm"]) > np.array(col["position_before_rms_mm"]))),
            "payload": payload,
            "bias": bias,
            "mounting_tilt_deg": tilt,
            "flagged_poses": int(np.sum(col["flagged_poses"])),
        },
        "sensor_matrix": sensor | {"robot": 1, "claim": SENSOR_MATRIX_CLAIM, "levels": sensor_rows},
        "independent_study": {"robot": "ur5e", "values": INDEPENDENT_UR5E, "ours": ours if robot.name == "ur5e" else None},
        "by_index": _by_index(study),
    }


def _by_index(study: ArmStudy) -> dict:
    """O1 against the task indices on the same robots and draws: predicted and achieved Ω_t errors per index, paired differences and t-tests."""
    k = len(study.robots)
    out: dict = {
        "robots": k,
        "compared_with": "O1",
        "target_source": study.task_target_source,
        "target_configurations": None if study.task_target_q is None else int(study.task_target_q.shape[0]),
        "indices": {},
    }
    head = study.by_index.get("O1", [])
    head_orientation = np.array([run.orientation for run in head]) * DEG
    head_position = np.array([run.position for run in head]) * MM
    for name, sel in study.selections.items():
        runs = study.by_index.get(name, [])
        orientation = np.array([run.orientation for run in runs]) * DEG
        position = np.array([run.position for run in runs]) * MM
        entry = {
            "poses": int(sel.chosen.shape[0]),
            "value": float(sel.history[-1]) if name != "O1" else sel.final_indices["O1"],
            "chosen_pool_rows": [int(v) for v in sel.chosen],
            "predicted_orientation_rms_crb_deg": sel.predicted["orientation"] * DEG,
            "predicted_position_rms_crb_mm": sel.predicted["position"] * MM,
            "converged": int(sum(run.converged for run in runs)),
            "orientation_rms_deg": [float(v) for v in orientation],
            "position_rms_mm": [float(v) for v in position],
            "orientation_rms_mean_deg": float(orientation.mean()) if k else None,
            "position_rms_mean_mm": float(position.mean()) if k else None,
        }
        if name != "O1" and k:
            entry["orientation_O1_minus_this_deg"] = [float(v) for v in head_orientation - orientation]
            entry["position_O1_minus_this_mm"] = [float(v) for v in head_position - position]
            entry["robots_better_orientation"] = int(np.sum(orientation < head_orientation))
        out["indices"][name] = entry
    if k >= 2 and len(study.by_index) >= 2:
        pairs = [("O1", name) for name in study.by_index if name != "O1"]
        for key, scale, attribute in (("paired_t_tests_orientation", DEG, "orientation"), ("paired_t_tests_position", MM, "position")):
            groups = {name: [getattr(run, attribute) * scale for run in runs] for name, runs in study.by_index.items()}
            out[key] = stats.pairwise_t_tests(groups, pairs=pairs, paired=True).as_dict()
    return out


def _sensor_verdict(rows: list[dict]) -> dict:
    """The sensor-matrix claim checked against our numbers: where the gain of calibration is lost."""
    base = next((r for r in rows if r["epsilon_percent"] == 0.0), None)
    before = rows[0]["orientation_before_rms_deg"]
    clean = base["orientation_after_rms_deg"] if base is not None else float("nan")
    losing = [r["epsilon_percent"] for r in rows if r["epsilon_percent"] > 0 and r["orientation_after_rms_deg"] - clean >= 0.5 * (before - clean)]
    worse = [r["epsilon_percent"] for r in rows if r["epsilon_percent"] > 0 and r["orientation_after_rms_deg"] > before]
    first_losing = min(losing) if losing else None
    agrees = first_losing is not None and first_losing <= 0.3 and all(r["orientation_after_rms_deg"] > before for r in rows if r["epsilon_percent"] >= 1.0)
    return {
        "orientation_before_rms_deg": before,
        "orientation_after_clean_rms_deg": clean,
        "first_level_losing_the_gain_percent": first_losing,
        "first_level_worse_than_before_percent": min(worse) if worse else None,
        "rule": "the gain is lost at the first level where orientation after exceeds the clean calibration by half the gain (before − clean); the claim agrees if that level is ≤ 0.3 % and every level ≥ 1 % is worse than before calibration",
        "agrees": bool(agrees),
    }


def _per_config(res: RobotResult, study: ArmStudy) -> dict:
    q = study.target.q / study.robot.joints.to_si
    out: dict = {c: q[:, k] for k, c in enumerate(study.robot.joints.columns)}
    for label, errs in (("before", res.before), ("after", res.after), ("floor", res.floor)):
        out[f"orientation_{label}_deg"] = errs.orientation * DEG
        out[f"orientation_no_heading_{label}_deg"] = errs.orientation_no_heading * DEG
        out[f"position_{label}_mm"] = errs.position * MM
    out["orientation_predicted_rms_deg"] = res.predicted["orientation_estimator"] * DEG
    out["orientation_crb_rms_deg"] = res.predicted["orientation_crb"] * DEG
    out["position_predicted_rms_mm"] = res.predicted["position_estimator"] * MM
    out["position_crb_rms_mm"] = res.predicted["position_crb"] * MM
    return out


def write_arm_study(study: ArmStudy, out_dir: Path, command: str, robot_source: str) -> dict:
    """Write every file of the arm study into ``out_dir``; returns ``results.json``'s content."""
    out_dir.mkdir(parents=True, exist_ok=True)
    robot = study.robot
    spec, joints = robot.params, robot.joints
    keys = spec.file_keys + BIAS_NAMES
    comments = [f"robot: {robot.name}", f"command: {command}"]
    files: dict = {"results": "results.json", "report_markdown": "report.md", "report_html": "report.html"}

    rows = [_robot_row(study, k, res) for k, res in enumerate(study.robots)]
    write_table(out_dir / "robots.csv", _columns(rows), comments=comments + ["one row per simulated robot; errors are RMS over the target pool Ω_t"])
    sensor_rows = _sensor_rows(study)
    write_table(out_dir / "sensor_matrix.csv", _columns(sensor_rows), comments=comments + ["robot 1 recorded through (I + E), E of relative size epsilon; the same noise at every level"])
    files["robots"] = "robots.csv"
    files["sensor_matrix"] = "sensor_matrix.csv"

    ident = study.analysis.identifiability
    kept = set(ident.identifiable)
    kinds = spec.kinds + ("force",) * 3 + ("torque",) * 3
    write_table(
        out_dir / "identifiability.csv",
        {
            "parameter": list(keys),
            "kind": list(kinds),
            "identifiable": [j in kept for j in range(len(keys))],
            "reason": [study.analysis.reasons.get(name, "") for name in study.analysis.names],
        },
        comments=comments + [f"rank {ident.rank} of {len(keys)}"],
    )
    files["identifiability"] = "identifiability.csv"

    factor = np.concatenate([spec.si_to_file_factor(), np.ones(6)])
    long: dict = {"robot": [], "parameter": [], "actual": [], "calibrated": [], "floor": [], "standard_error": []}
    for k, res in enumerate(study.robots):
        out = res.calibration.outcome
        actual = np.concatenate([res.calibration.p_actual, res.calibration.bias_actual]) * factor
        calibrated = np.concatenate([out.p, out.bias]) * factor
        floor = np.concatenate([res.p_floor, res.calibration.bias_actual]) * factor
        se = out.standard_errors * factor
        for j, key in enumerate(keys):
            long["robot"].append(k + 1)
            long["parameter"].append(key)
            long["actual"].append(float(actual[j]))
            long["calibrated"].append(float(calibrated[j]))
            long["floor"].append(float(floor[j]))
            long["standard_error"].append(float(se[j]))
    write_table(out_dir / "parameters.csv", long, comments=comments + ["values in the unit of the parameter's key (bias: N, N·m); floor: the noise-free calibration limit, bias = actual"])
    files["parameters"] = "parameters.csv"

    write_table(out_dir / "errors_target_robot1.csv", _per_config(study.robots[0], study), comments=comments + ["robot 1: errors at every configuration of Ω_t"])
    files["errors_target_robot1"] = "errors_target_robot1.csv"

    to_file = joints.to_si
    chosen = {"pool_row": [int(v) for v in study.chosen]} | {c: study.whole.q[study.chosen, k] / to_file[k] for k, c in enumerate(joints.columns)}
    write_table(out_dir / "chosen_O1.csv", chosen, comments=comments + [f"O1 = {study.selection_indices['O1']!r} (DETMAX, {len(study.chosen)} of {len(study.whole)})"])
    target = {c: study.target.q[:, k] / to_file[k] for k, c in enumerate(joints.columns)} | {c: study.target.position[:, k] * MM for k, c in enumerate(POSITION_COLUMNS)}
    write_table(out_dir / "pool_target.csv", target, comments=comments + ["Ω_t: tool centre at nominal parameters, base frame"])
    files["chosen"] = "chosen_O1.csv"
    files["pool_target"] = "pool_target.csv"
    task_chosen = {}
    for name, sel in study.selections.items():
        if name == "O1":
            continue
        columns = {"pool_row": [int(v) for v in sel.chosen]} | {c: study.whole.q[sel.chosen, k] / to_file[k] for k, c in enumerate(joints.columns)}
        write_table(out_dir / f"chosen_{name}.csv", columns, comments=comments + [f"{name} = {float(sel.history[-1])!r} (DETMAX, {len(sel.chosen)} of {len(study.whole)})"])
        task_chosen[name] = f"chosen_{name}.csv"
    if task_chosen:
        files["chosen_task"] = task_chosen

    col = _columns(rows)
    fig_robots = _figure_robots(
        np.array(col["orientation_before_rms_deg"]), np.array(col["orientation_after_rms_deg"]), np.array(col["orientation_floor_rms_deg"]),
        np.array(col["position_before_rms_mm"]), np.array(col["position_after_rms_mm"]), np.array(col["position_floor_rms_mm"]), out_dir / "fig_robots.png",
    )
    scol = _columns(sensor_rows)
    fig_sensor = _figure_sensor_matrix(
        np.array(scol["epsilon_percent"]), np.array(scol["orientation_after_rms_deg"]), np.array(scol["orientation_no_heading_after_rms_deg"]),
        float(scol["orientation_before_rms_deg"][0]), out_dir / "fig_sensor_matrix.png",
    )
    figs = {"robots": fig_robots, "sensor_matrix": fig_sensor}
    files["figures"] = {key: path.name for key, path in figs.items()}

    results = json_safe(_results(study, command, robot_source, files, rows, sensor_rows))
    assert isinstance(results, dict)
    write_json(out_dir / "results.json", results)
    document = build_arm_document(results, figs)
    (out_dir / "report.md").write_text(document.to_markdown(), encoding="utf-8")
    (out_dir / "report.html").write_text(document.to_html(), encoding="utf-8")
    return results


# -- figures (drawn from the CSV columns only) -----------------------------------------------
def _figure_robots(ori_before: np.ndarray, ori_after: np.ndarray, ori_floor: np.ndarray, pos_before: np.ndarray, pos_after: np.ndarray, pos_floor: np.ndarray, path: Path) -> Path:
    """Per-robot RMS orientation and position errors before, after and at the floor."""
    from wrenchcal.report.figures import _save, plt

    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.4))
    robots = np.arange(1, len(ori_before) + 1)
    for ax, (before, after, floor, unit) in zip(axes, ((ori_before, ori_after, ori_floor, "TCP orientation (°)"), (pos_before, pos_after, pos_floor, "TCP position (mm)"))):
        ax.plot(robots, before, "o", label="before (nominal model)")
        ax.plot(robots, after, "s", label="after calibration")
        ax.plot(robots, floor, "_", ms=14, mew=2, color="k", label="floor (cannot be corrected)")
        ax.set_xlabel("robot")
        ax.set_ylabel(f"RMS over Ω_t, {unit}")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return _save(fig, path)


def _figure_sensor_matrix(epsilon_percent: np.ndarray, after: np.ndarray, after_no_heading: np.ndarray, before: float, path: Path) -> Path:
    """Orientation after calibration against the relative error of the sensor's calibration matrix."""
    from wrenchcal.report.figures import _save, plt

    fig, ax = plt.subplots(figsize=(4.8, 3.4))
    x = np.where(epsilon_percent > 0, epsilon_percent, np.nan)
    ax.plot(x, after, "o-", label="after calibration")
    ax.plot(x, after_no_heading, "s--", label="after, heading removed")
    ax.axhline(before, color="k", ls=":", label="before calibration")
    if np.any(epsilon_percent == 0):
        ax.axhline(float(after[epsilon_percent == 0][0]), color="tab:green", ls="--", lw=1, label="after, exact sensor matrix")
    ax.set_xscale("log")
    ax.set_xlabel("sensor calibration-matrix error ε (%)")
    ax.set_ylabel("TCP orientation RMS over Ω_t (°)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


# -- the report ------------------------------------------------------------------------
def _stat(summary: dict, key: str = "mean", digits: int = 3) -> str:
    return _f(summary.get(key), digits)


def _same_axis_sentence(eliminated: list[dict]) -> str:
    """The tied rotations of this robot (individual offsets of parallel joints, sensor rotation ≡ last joint), from the reasons."""
    tied = [e["key"] for e in eliminated if "same axis" in e["reason"]]
    if not tied:
        return "This arm has no rotations that only show as a sum (no parallel joints)."
    return (
        "Individual offsets of parallel joints, and any rotation that turns the tool about the same axis as another in every pose "
        f"(here {', '.join('`' + k + '`' for k in tied)}): only their sum is seen, and one parameter of each group carries it."
    )


def _absorption(levels: list[dict]) -> str:
    """Where the fit put the largest sensor-matrix error, in words and numbers."""
    top = max(levels, key=lambda r: r["epsilon_percent"])
    if top["epsilon_percent"] <= 0:
        return ""
    sensor = math.hypot(top["betaS_change_deg"], top["gammaS_change_deg"])
    mounting = math.hypot(top["beta0_change_deg"], top["gamma0_change_deg"])
    where = "the sensor-rotation angles, which turn the tool" if sensor > mounting else "the mounting tilt, which does not turn the tool of an arm"
    return (
        f"At ε = {top['epsilon_percent']:g} % the fit absorbs E mostly as {where} (sensor rotation moved {sensor:.3f}°, mounting tilt "
        f"{mounting:.3f}°); what it cannot absorb shows as a noise inflation of {top['noise_inflation_force']:.2f} (forces) and "
        f"{top['noise_inflation_torque']:.2f} (torques) — the only sign in the data, since no residual test can tell a calibration-matrix "
        "error from a robot error."
    )


def build_arm_document(results: dict, figs: dict) -> Document:
    """The report, from ``results.json``'s content only (so it says what the data say)."""
    robot = results["robot"]
    s = results["settings"]
    mc = results["monte_carlo"]
    ident = results["identifiability"]
    ori, ori_nh, pos = mc["orientation_deg"], mc["orientation_no_heading_deg"], mc["position_mm"]
    pay, bias, share = mc["payload"], mc["bias"], mc["share_worse"]
    sm = results["sensor_matrix"]
    doc = Document(f"wrenchcal arm study: {robot}{' (quick)' if s['quick'] else ''}")

    doc.paragraph(
        f"Gravity-only calibration of a simulated `{robot}` ({results['robot_source']}): {s['robots']} robots drawn from factory tolerances "
        f"(σ {s['tolerances']['length_sigma_mm']:g} mm on lengths, {s['tolerances']['angle_sigma_deg']:g}° on angles), an unknown payload "
        f"(mass ±{100 * s['tolerances']['mass_relative_half_width']:g} %, CoG ±{s['tolerances']['cog_half_width_mm']:g} mm) and sensor bias "
        f"(±{s['tolerances']['bias_force_half_width_N']:g} N, ±{s['tolerances']['bias_torque_half_width_Nm']:g} N·m), each recorded at the same "
        f"{s['poses']} DETMAX poses, {s['samples_per_pose']} samples per pose, noise σ {s['noise_sigma_per_sample']['force_N']:g} N and "
        f"{s['noise_sigma_per_sample']['torque_Nm']:g} N·m per axis per sample (ATI Mini45-like), and calibrated with `wrenchcal calibrate`'s own code. "
        f"Errors are evaluated on {s['target_size']} target configurations Ω_t; per robot the RMS over Ω_t, then the mean over robots."
    )
    doc.paragraph(f"Command: `{results['command']}`")

    doc.heading("What gravity-only calibration corrects, and what it cannot")
    doc.paragraph(
        f"**It corrects** the payload (mass to {_f(pay['mass_g']['after']['rms'], 2)} g RMS from {_f(pay['mass_g']['before']['rms'], 0)} g, "
        f"centre of gravity to {_f(pay['cog_mm']['after']['rms'], 3)} mm from {_f(pay['cog_mm']['before']['rms'], 1)} mm), the sensor bias "
        f"(force {_f(bias['force_N']['after']['rms'], 4)} N from {_f(bias['force_N']['before']['rms'], 2)} N, torque "
        f"{_f(bias['torque_Nm']['after']['rms'], 5)} N·m from {_f(bias['torque_Nm']['before']['rms'], 3)} N·m), the mounting tilt "
        f"(direction of gravity in the base frame to {_stat(mc['mounting_tilt_deg']['after'], 'mean', 4)}° from {_stat(mc['mounting_tilt_deg']['before'], 'mean', 4)}°), and "
        f"every joint-angle offset and link twist the wrench can tell apart: the TCP orientation error goes from {_stat(ori['before'])}° to "
        f"{_stat(ori['after'])}° ({_stat(ori_nh['before'])}° → {_stat(ori_nh['after'])}° once the heading about gravity is removed)."
    )
    doc.paragraph(
        "**It cannot correct** anything gravity does not see. Translations: no link length, joint offset along an axis or sensor/tool "
        "position changes the direction of gravity in the sensor frame. The heading about gravity: a rotation of the whole arm about the "
        "vertical (the mounting's heading, joint 1's offset when joint 1 is vertical) leaves every wrench unchanged. "
        + _same_axis_sentence(ident["eliminated"])
        + f" What stays — the floor, the "
        f"error of a model that fits every wrench of the actual robot exactly — is {_stat(ori['floor'])}° in orientation (all of it heading: "
        f"{_stat(ori_nh['floor'], 'mean', 6)}° without it) and {_stat(pos['floor'])} mm in position, against {_stat(pos['before'])} mm before "
        f"calibration and {_stat(pos['after'])} mm after. "
        + ("Position therefore improves little" if pos["floor"]["mean"] >= 0.5 * pos["before"]["mean"] else "Position improves")
        + f": the part a perfect calibration could remove is "
        f"{_stat(pos['correctable'])} mm RMS (the two parts are vectors and do not add), and {_pct(share['position'])} of the robots end up worse in position "
        f"({_pct(share['orientation'])} in orientation)."
        + (
            f" The parts partly cancel before calibration (√(floor² + correctable²) = {math.hypot(pos['floor']['mean'], pos['correctable']['mean']):.3f} mm "
            f"against {_stat(pos['before'])} mm): the visible orientation errors often offset some of the invisible translation errors at the tool, "
            f"and calibration removes the offsetting part too — for {_pct(mc['share_floor_above_before'])} of the robots the floor alone exceeds the error "
            "before calibration, and a robot whose floor is near its error before is made worse by the noise that calibration leaves."
            if math.hypot(pos["floor"]["mean"], pos["correctable"]["mean"]) > pos["before"]["mean"]
            else ""
        )
    )

    doc.heading("Headline, beside an independent study")
    ind = results["independent_study"]
    if ind["ours"] is not None:
        v, o = ind["values"], ind["ours"]
        doc.table(
            ["quantity", "independent study (UR5e, 60 poses)", "wrenchcal"],
            [
                ["payload mass error after (g)", f"±{v['payload_mass_g']:g}", f"{_f(o['payload_mass_g'], 3)} RMS"],
                ["payload CoG error after (mm)", f"±{v['payload_cog_mm']:g}", f"{_f(o['payload_cog_mm'], 4)} RMS"],
                ["TCP orientation before → after (°)", f"{v['orientation_before_deg']:g} → {v['orientation_after_deg']:g}", f"{_f(o['orientation_before_deg'])} → {_f(o['orientation_after_deg'])}"],
                ["TCP position before → after (mm)", f"{v['position_before_mm']:g} → {v['position_after_mm']:g}", f"{_f(o['position_before_mm'])} → {_f(o['position_after_mm'])}"],
                ["robots worse in position", _pct(v["position_worse_share"]), _pct(o["position_worse_share"])],
                ["sensor-matrix error that loses the gain (%)", f"≈ {v['sensor_matrix_threshold_percent']:g}", _f(o["sensor_matrix_threshold_percent"], 1)],
            ],
            caption="Independent figures as reported; ours are the means over robots of the per-robot RMS over Ω_t (payload: RMS over robots).",
        )
        doc.paragraph(
            "Nothing here is tuned to the independent figures. Differences we understand: the independent study's workspace, TCP and "
            "statistics are not known to us (ours: the joint box of the robot file, a tool centre "
            f"{_f(float(np.linalg.norm(results['workspace']['tcp_sensor_frame_mm'])), 0)} mm from the sensor, means of per-robot RMS). "
            "The position figures are dominated by the floor, i.e. by the draw of the invisible translations, heading and parallel-joint "
            f"offsets, so they vary from robot to robot (before: {_stat(pos['before'], 'min')}–{_stat(pos['before'], 'max')} mm) and with the "
            f"tolerance model; the share of robots made worse is a count among {mc['robots']} robots (binomial standard error about "
            f"{_pct(math.sqrt(max(share['position'] * (1 - share['position']), 0.01) / mc['robots']))}), and it depends on how far the floor "
            "sits below the error before (above), i.e. on the tool-centre distance and the workspace, which set how much of the invisible "
            "translation the visible rotations offset."
        )
    else:
        doc.paragraph("The independent study's figures are for the UR5e; they are listed in results.json under `independent_study`.")

    doc.heading("Identifiability")
    agree = ident["independent_study"]
    verdict = "" if agree is None else f"; an independent study found {agree['rank']} of {agree['parameters']}: {'they agree' if agree['agrees'] else 'they differ'}"
    doc.paragraph(
        f"Rank of the augmented model (kinematic and core parameters, 6 biases) over Ω ({s['pool_size']} configurations): "
        f"**{ident['rank_text']}**{verdict}. Every eliminated parameter keeps its drawing value; the reasons are computed from the model."
    )
    doc.table(["parameter", "reason"], [[e["key"], e["reason"]] for e in ident["eliminated"]], caption="Eliminated parameters (in the order of the analysis)")
    doc.paragraph("Identified: " + ", ".join(f"`{k}`" for k in ident["identifiable"]) + ".")

    doc.heading("Calibration poses")
    sel = results["selection"]
    doc.paragraph(f"DETMAX on O1 chose {sel['poses']} of {s['pool_size']} configurations (O1 = {sel['final_indices']['O1']:.4g}; `chosen_O1.csv`).")

    _task_index_section(doc, results)

    doc.heading("Monte Carlo: errors on Ω_t")
    rows = []
    for label, summary, unit in (("TCP orientation (°)", ori, 4), ("TCP orientation, heading removed (°)", ori_nh, 4), ("TCP position (mm)", pos, 3)):
        rows.append(
            [label, _stat(summary["before"], "mean", unit), _stat(summary["after"], "mean", unit), _stat(summary["floor"], "mean", unit),
             _stat(summary["correctable"], "mean", unit), _stat(summary["estimation"], "mean", unit),
             _stat(summary["predicted_estimator"], "mean", unit) if "predicted_estimator" in summary else "–",
             _stat(summary["predicted_crb"], "mean", unit) if "predicted_crb" in summary else "–"]
        )
    doc.table(
        ["error", "before", "after", "floor (cannot)", "correctable", "after − floor (noise)", "predicted RMS", "Cramér–Rao RMS"],
        rows,
        caption="Mean over robots of the per-robot RMS over Ω_t. floor: the noise-free calibration limit against the actual robot; correctable: nominal against floor; "
        "after − floor: calibrated against floor, which the first-order prediction from the calibration's covariance and the Cramér–Rao bound (known noise) estimate.",
    )
    doc.paragraph(
        f"Robots made worse by calibration: {_pct(share['orientation'])} in orientation, {_pct(share['orientation_no_heading'])} in orientation without heading, "
        f"{_pct(share['position'])} in position (of {mc['robots']}; {mc['flagged_poses']} poses flagged as outliers in all). Spread of the per-robot RMS after: "
        f"orientation {_stat(ori['after'], 'min', 4)}–{_stat(ori['after'], 'max', 4)}°, position {_stat(pos['after'], 'min')}–{_stat(pos['after'], 'max')} mm."
    )
    doc.table(
        ["payload and bias", "before (RMS over robots)", "after (RMS over robots)", "after, largest", "Cramér–Rao SD (mean)"],
        [
            ["mass (g)", _f(pay["mass_g"]["before"]["rms"], 1), _f(pay["mass_g"]["after"]["rms"], 3), _f(pay["mass_g"]["after"]["max_abs"], 3), _f(pay["mass_g"]["crb_sd_mean"], 3)],
            ["CoG, sensor frame (mm)", _f(pay["cog_mm"]["before"]["rms"], 2), _f(pay["cog_mm"]["after"]["rms"], 4), _f(pay["cog_mm"]["after"]["max"], 4), "–"],
            ["bias force (N)", _f(bias["force_N"]["before"]["rms"], 3), _f(bias["force_N"]["after"]["rms"], 5), _f(bias["force_N"]["after"]["max"], 5), _f(bias["force_N"]["crb_sd_mean"], 5)],
            ["bias torque (N·m)", _f(bias["torque_Nm"]["before"]["rms"], 4), _f(bias["torque_Nm"]["after"]["rms"], 6), _f(bias["torque_Nm"]["after"]["max"], 6), _f(bias["torque_Nm"]["crb_sd_mean"], 6)],
        ],
        caption="Errors of the calibrated payload and bias (CoG and bias: norm of the error vector).",
    )
    doc.figure(figs["robots"], "Per-robot RMS errors on Ω_t before, after and at the floor (robots.csv)")

    doc.heading("The sensor's own calibration matrix")
    levels = sm["levels"]
    doc.table(
        ["ε (%)", "orientation after (°)", "heading removed (°)", "position after (mm)", "βS change (°)", "γS change (°)", "β0 change (°)", "γ0 change (°)", "σ inflation F / T"],
        [
            [_f(r["epsilon_percent"], 1), _f(r["orientation_after_rms_deg"], 4), _f(r["orientation_no_heading_after_rms_deg"], 4), _f(r["position_after_rms_mm"]),
             _f(r["betaS_change_deg"], 4), _f(r["gammaS_change_deg"], 4), _f(r["beta0_change_deg"], 4), _f(r["gamma0_change_deg"], 4), f"{_f(r['noise_inflation_force'], 2)} / {_f(r['noise_inflation_torque'], 2)}"]
            for r in levels
        ],
        caption=f"Robot 1 recorded through (I + E), E random of relative size ε, the same noise at every level; orientation before calibration {_f(sm['orientation_before_rms_deg'], 4)}°. "
        "Changes: calibrated minus actual.",
    )
    worse = sm["first_level_worse_than_before_percent"]
    lose = sm["first_level_losing_the_gain_percent"]
    doc.paragraph(
        f"**Claim: {SENSOR_MATRIX_CLAIM}.** Our numbers: without the error the calibration reaches {_f(sm['orientation_after_clean_rms_deg'], 4)}°; "
        + (f"from ε = {lose:g} % it has lost at least half its gain" if lose is not None else "no level tested loses half the gain")
        + (f", and from ε = {worse:g} % orientation is worse than before calibration ({_f(sm['orientation_before_rms_deg'], 4)}°)" if worse is not None else "")
        + f". {'Our numbers agree with the claim' if sm['agrees'] else 'Our numbers do not support the claim as stated'} (rule in results.json). "
        + _absorption(levels)
    )
    doc.figure(figs["sensor_matrix"], "Orientation after calibration against the sensor calibration-matrix error (sensor_matrix.csv)")

    doc.heading("Files")
    files = results["files"]
    doc.paragraph(
        "Every number and figure above is recomputable from the files beside this report: `robots.csv` (one row per robot, unit-suffixed columns), "
        "`sensor_matrix.csv`, `identifiability.csv`, `parameters.csv`, `errors_target_robot1.csv`, `chosen_O1.csv`, `pool_target.csv` and "
        f"`results.json` (keys in docs/arm_study.md). Figures: {', '.join('`' + v + '`' for v in files['figures'].values())}."
    )
    return doc


def _task_index_section(doc: Document, results: dict) -> None:
    """The report's comparison of O1 with the task indices (results.json ``by_index``), when any is compared."""
    by = results["by_index"]
    if len(by["indices"]) < 2:
        return
    doc.heading("O1 against the task indices: " + ", ".join(name for name in by["indices"] if name != "O1"))
    tests = {t["group_b"]: t for t in by.get("paired_t_tests_orientation", {}).get("tests", [])}
    rows = []
    for name, v in by["indices"].items():
        t = tests.get(name)
        rows.append(
            [name, _f(v["predicted_orientation_rms_crb_deg"], 4), _f(v["orientation_rms_mean_deg"], 4), _f(v["predicted_position_rms_crb_mm"]), _f(v["position_rms_mean_mm"]),
             f"{v['converged']}/{by['robots']}", "–" if t is None else f"{t['t_stat']:+.2f}", "–" if t is None else f"{t['pvalue']:.3g}",
             "–" if t is None else ("yes" if t["significant"] else "no")]
        )
    source = "Ω_t" if by["target_source"] == "omega_t" else f"`{by['target_source']}`"
    doc.table(
        ["index", "predicted orientation RMS (°)", "achieved (°)", "predicted position RMS (mm)", "achieved (mm)", "converged", "paired t vs O1 (orientation)", "p", "significant (Bonferroni)"],
        rows,
        caption=f"Each index's {results['settings']['poses']} DETMAX poses (the task indices over the targets {source}); every robot recorded at each index's poses "
        "with the same draws and calibrated. Predicted: the Cramér–Rao bound at nominal and the study's noise, before any robot is drawn, RMS over Ω_t; "
        "achieved: mean over robots of the per-robot RMS over Ω_t after calibration (the noise part only shrinks: the floor stays). "
        "t > 0: O1 has the larger orientation error.",
    )


__all__ = ["ARM_RESULTS_FORMAT", "build_arm_document", "write_arm_study", "PoseErrors"]
