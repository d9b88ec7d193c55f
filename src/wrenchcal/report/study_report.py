"""``wrenchcal reproduce``: the study's files — tables as data, figures, report.

Writes into the output folder (all named in ``results.json`` under ``files``):

* ``results.json`` — every table as data (schema: ``docs/results_schema.json``,
  described in ``docs/results.md``); no wall-clock times, so the same seed gives
  the same bytes;
* ``report.md`` and a self-contained ``report.html`` (figures embedded);
* ``fig_*.png``;
* parameter sets in the parameter-file convention: ``params_nominal.json``,
  ``params_actual.json``, ``params_identified.json`` (with standard errors),
  ``params_identified_noise_free.json``;
* ``pool_whole.csv`` (Ω), ``pool_target.csv`` (Ω_t), ``chosen_O1.csv`` … (the
  configurations each index chose, with their row in Ω);
* ``errors_whole.csv``, ``errors_target.csv`` — per-configuration errors before and
  after, and the predicted RMS error, from which every error table and figure of
  the report's headline tables (2, 3, shares) and Figures 7–8 can be
  recomputed; the other tables come from further calibrations of the same study
  and are given in results.json only.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path
from typing import Callable

import numpy as np

from wrenchcal import __version__, stats
from wrenchcal.design import INDEX_I
from wrenchcal.io import json_safe, write_json, write_parameters, write_table
from wrenchcal.observability import INDEX_NAMES
from wrenchcal.report import figures
from wrenchcal.robots.base import POSITION_COLUMNS
from wrenchcal.robots.medrue import MedRUE
from wrenchcal.study import Calibration, Study, StudySettings
from wrenchcal.validate import Errors

RESULTS_FORMAT = "wrenchcal-results/1"
MM = 1e3
PLANNED_COMPARISON_ALPHA = 0.05
"""Significance level of the one planned comparison of ``task_index`` (the selection index against I), uncorrected."""


def paper_values() -> dict:
    """The paper's published numbers (Tables 1–6 and counts), as shipped with wrenchcal."""
    return json.loads(resources.files("wrenchcal.report").joinpath("paper_values.json").read_text(encoding="utf-8"))


def _f(value: float | None, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def _summary(values: np.ndarray) -> dict:
    return stats.error_summary(values).as_dict()


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _calibration_tables(cal: Calibration) -> dict:
    """Tables 2 and 3 (and the predicted limits) of one calibration, errors in mm, N, N·m."""
    out: dict = {}
    for where, before, after, predicted in (
        ("whole", cal.before_whole, cal.after_whole, cal.predicted_whole),
        ("target", cal.before_target, cal.after_target, cal.predicted_target),
    ):
        b_pos, a_pos = stats.error_summary(before.position_norm * MM), stats.error_summary(after.position_norm * MM)
        out[where] = {
            "position_mm": {
                "before": b_pos.as_dict(),
                "after": a_pos.as_dict(),
                "improvement_percent": stats.improvement_percent(b_pos, a_pos).as_dict(),
                "after_rms_mm": _rms(after.position_norm * MM),
                "predicted_rms_estimator_mm": _rms(predicted["estimator"] * MM),
                "predicted_rms_crb_mm": _rms(predicted["crb"] * MM),
            },
        }
        for key, b, a in (("force_N", before.force_norm, after.force_norm), ("torque_Nm", before.torque_norm, after.torque_norm)):
            bs, as_ = stats.error_summary(b), stats.error_summary(a)
            out[where][key] = {"before": bs.as_dict(), "after": as_.as_dict(), "improvement_percent": stats.improvement_percent(bs, as_).as_dict()}
        out[where]["position_shares_after"] = stats.distribution_shares(after.position_norm * MM).as_dict()
    result = cal.result
    out["identification"] = {
        "success": bool(result.success),
        "status": result.status.name,
        "message": result.message,
        "iterations": int(result.iterations),
        "shortened_steps": int(result.shortened_steps),
        "rejected_trials": int(result.rejected_trials),
        "residual_rms": float(result.residual_rms),
        "condition_number": float(result.condition_number) if math.isfinite(result.condition_number) else None,
    }
    return out


def _error_if_known(study: Study, cal: Calibration) -> dict[str, float]:
    """Predicted RMS position error on Ω_t (mm), and what it would be if a kind of parameter were known exactly.

    With ``A = mean_i J_x,iᵀ J_x,i`` over Ω_t and the estimator covariance ``Σ``,
    the predicted mean-square error is ``trace(A Σ)``. Knowing the group ``g`` exactly
    leaves the conditional covariance of the others,
    ``Σ_rr − Σ_rg Σ_gg⁻¹ Σ_gr`` (``r`` the rest), whose predicted error is given
    under ``<kind>_known``.
    """
    free = np.asarray(study.identifiability.identifiable)
    jx = study.robot.jacobians(study.target.q, cal.result.p).d_position[:, :, free]
    a = np.einsum("nik,nil->kl", jx, jx) / len(jx)
    sigma = cal.estimator_covariance
    kinds = np.array([study.robot.params.kinds[j] for j in free])
    out = {"all": float(np.sqrt(max(np.trace(a @ sigma), 0.0))) * MM}
    for kind in ("length", "angle"):
        g, rest = kinds == kind, kinds != kind
        s_rr, s_rg, s_gg = sigma[np.ix_(rest, rest)], sigma[np.ix_(rest, g)], sigma[np.ix_(g, g)]
        conditional = s_rr - s_rg @ np.linalg.solve(s_gg, s_rg.T)
        out[f"{kind}s_known"] = float(np.sqrt(max(np.trace(a[np.ix_(rest, rest)] @ conditional), 0.0))) * MM
    return out


def _results(study: Study, settings: StudySettings, files: dict) -> dict:
    robot = study.robot
    spec = robot.params
    free = np.asarray(study.identifiability.identifiable)
    paper = paper_values()
    in_file_units = {
        key: spec.to_file_units(vector)
        for key, vector in (
            ("nominal", spec.nominal), ("actual", study.headline.p_actual), ("identified_noise_free", study.noise_free.p),
            ("identified", study.headline.result.p), ("standard_error", study.headline.result.standard_errors),
        )
    }
    head = study.headline
    ident = study.identifiability
    errors_model = settings.errors
    table1 = []
    for j, name in enumerate(spec.names):
        table1.append(
            {
                "name": name,
                "key": spec.file_keys[j],
                "group": spec.groups[j],
                "identifiable": bool(j in set(free.tolist())),
                **{column: values[spec.file_keys[j]] for column, values in in_file_units.items()},
                "paper": paper["table1"].get(name),
            }
        )
    noise_free_err = np.abs(study.noise_free.p - head.p_actual)[free] / np.maximum(np.abs(head.p_actual[free]), 1e-3)
    index_table = {
        where: {
            name: {
                "force_N": _summary(getattr(cal, f"after_{where}").force_norm),
                "torque_Nm": _summary(getattr(cal, f"after_{where}").torque_norm),
                "position_mm": _summary(getattr(cal, f"after_{where}").position_norm * MM),
                "predicted_rms_estimator_mm": _rms(getattr(cal, f"predicted_{where}")["estimator"] * MM),
                "converged": bool(cal.result.success),
            }
            for name, cal in study.by_index.items()
        }
        for where in ("whole", "target")
    }
    # Table 5 is the paper's comparison of its five indices; I is compared in the paired Monte Carlo
    groups = {name: cal.after_whole.position_norm * MM for name, cal in study.by_index.items() if name in INDEX_NAMES}
    normal_rng = np.random.default_rng(np.random.SeedSequence(settings.seed).spawn(10)[-1])
    normality = {name: stats.normality_ks(values[:2000], rng=normal_rng, n_mc_samples=999).as_dict() for name, values in groups.items()}
    table5: dict = {"normality_whole_first_2000": normality}
    if len(groups) >= 2:
        table5["anova_whole"] = stats.one_way_anova(groups).as_dict()
        paper_pairs = [pair for pair in (("O1", "O2"), ("O1", "O5"), ("O2", "O5")) if pair[0] in groups and pair[1] in groups]
        if paper_pairs:
            table5["t_tests_paper_pairs"] = stats.pairwise_t_tests(groups, pairs=paper_pairs).as_dict()
        table5["t_tests_all_pairs"] = stats.pairwise_t_tests(groups).as_dict()
    table6 = []
    for level, cal in study.by_noise.items():
        noise = settings.noise.scaled(level)
        table6.append(
            {
                "force_bound_N": level,
                "torque_bound_Nm": noise.torque_bound,
                "position_mm": _summary(cal.after_target.position_norm * MM),
                "predicted_rms_estimator_mm": _rms(cal.predicted_target["estimator"] * MM),
                "predicted_rms_crb_mm": _rms(cal.predicted_target["crb"] * MM),
                "converged": bool(cal.result.success),
                "paper": paper["table6"].get(f"{level:.1f}"),
            }
        )
    mc = [_calibration_tables(cal) for cal in study.monte_carlo]

    def spread(path: Callable[[dict], float]) -> dict:
        values = np.array([path(t) for t in mc], dtype=float)
        if values.size == 0:
            return {"count": 0, "mean": None, "std": None, "min": None, "max": None}
        return {
            "count": int(values.size),
            "mean": float(values.mean()),
            "std": float(values.std(ddof=1)) if values.size > 1 else None,
            "min": float(values.min()),
            "max": float(values.max()),
        }

    def position_spread(where: str, when: str, stat: str) -> dict:
        return spread(lambda t: t[where]["position_mm"][when][stat])

    pooled = [t["target"]["position_mm"]["after_rms_mm"] ** 2 for t in mc]
    monte_carlo = {
        "robots": len(mc),
        "converged": int(sum(t["identification"]["success"] for t in mc)),
        "target_after_rms_pooled_mm": float(np.sqrt(np.mean(pooled))) if pooled else None,
        "per_robot": [
            {
                "status": t["identification"]["status"],
                "iterations": t["identification"]["iterations"],
                "target_after_mean_mm": t["target"]["position_mm"]["after"]["mean"],
                "target_after_max_mm": t["target"]["position_mm"]["after"]["max"],
                "target_before_mean_mm": t["target"]["position_mm"]["before"]["mean"],
                "whole_after_mean_mm": t["whole"]["position_mm"]["after"]["mean"],
                "whole_after_max_mm": t["whole"]["position_mm"]["after"]["max"],
                "whole_before_mean_mm": t["whole"]["position_mm"]["before"]["mean"],
                "target_after_rms_mm": t["target"]["position_mm"]["after_rms_mm"],
                "target_predicted_rms_estimator_mm": t["target"]["position_mm"]["predicted_rms_estimator_mm"],
            }
            for t in mc
        ],
        "spread": {
            f"{where}_{when}_{stat}_mm": position_spread(where, when, stat)
            for where in ("whole", "target")
            for when in ("before", "after")
            for stat in ("mean", "max", "std")
        }
        | {
            "target_after_rms_mm": spread(lambda t: t["target"]["position_mm"]["after_rms_mm"]),
            "target_predicted_rms_estimator_mm": spread(lambda t: t["target"]["position_mm"]["predicted_rms_estimator_mm"]),
            "whole_after_rms_mm": spread(lambda t: t["whole"]["position_mm"]["after_rms_mm"]),
            "whole_predicted_rms_estimator_mm": spread(lambda t: t["whole"]["position_mm"]["predicted_rms_estimator_mm"]),
        },
    }
    runs = study.monte_carlo_by_index
    by_index_mc: dict = {"robots": len(mc), "indices": {}}
    task_rms = np.array([run.target_rms_mm for run in runs[INDEX_I]]) if INDEX_I in runs else None
    for name, items in runs.items():
        target_rms = np.array([run.target_rms_mm for run in items])
        whole_rms = np.array([run.whole_rms_mm for run in items])
        predicted = study.selections[name].predicted_target_rms
        by_index_mc["indices"][name] = {
            "converged": int(sum(run.converged for run in items)),
            "target_rms_mm": [float(v) for v in target_rms],
            "target_rms_mean_mm": float(target_rms.mean()) if len(items) else None,
            "target_rms_std_mm": float(target_rms.std(ddof=1)) if len(items) > 1 else None,
            "whole_rms_mean_mm": float(whole_rms.mean()) if len(items) else None,
            "predicted_target_rms_crb_mm": predicted["crb"] * MM,
            "predicted_target_rms_estimator_mm": predicted["estimator"] * MM,
        }
        if task_rms is not None:
            by_index_mc["indices"][name]["target_rms_minus_I_mm"] = [float(v) for v in target_rms - task_rms]
    if len(mc) >= 2 and len(runs) >= 2:
        groups_mc = {name: [run.target_rms_mm for run in items] for name, items in runs.items()}
        head_name = settings.selection_index
        pairs = [(head_name, name) for name in runs if name != head_name]
        by_index_mc["paired_t_tests_target"] = stats.pairwise_t_tests(groups_mc, pairs=pairs, paired=True).as_dict()
        if task_rms is not None:
            pairs_i = [(name, INDEX_I) for name in runs if name != INDEX_I]
            by_index_mc["paired_t_tests_target_vs_I"] = stats.pairwise_t_tests(groups_mc, pairs=pairs_i, paired=True).as_dict()
    if not isinstance(robot, MedRUE):
        raise TypeError(f"the paper's study report needs the MedRUE, got {robot.name}")
    config = robot.config
    return {
        "format": RESULTS_FORMAT,
        "wrenchcal_version": __version__,
        "robot": robot.name,
        "seed": settings.seed,
        "settings": {
            "quick": settings.quick,
            "pool_size": len(study.whole),
            "target_size": len(study.target),
            "n_calibration": settings.n_calibration,
            "indices": list(settings.indices),
            "selection_index": settings.selection_index,
            "noise": {
                "force_bound_N": settings.noise.force_bound,
                "torque_bound_Nm": settings.noise.torque_bound,
                "bound_sigmas": settings.noise.bound_sigmas,
                "sigma_force_N": float(settings.noise.sigma[0]),
                "sigma_torque_Nm": float(settings.noise.sigma[3]),
                "samples_per_configuration": settings.noise.samples,
            },
            "noise_levels_N": list(settings.noise_levels),
            "parameter_errors": {
                "length_mm": errors_model.length_error * MM,
                "angle_deg": math.degrees(errors_model.angle_error),
                "mass_kg": errors_model.mass_error,
                "which": errors_model.which,
            },
            "monte_carlo_robots": settings.monte_carlo,
            "weighted": settings.weighted,
            "method": settings.identify.method,
        },
        "files": files,
        "workspace": {
            "limits": config["joints"] | config["mechanism"],
            "whole": config["pools"]["whole"] | {"configurations": len(study.whole), "dropped_positions": study.whole.dropped_positions},
            "target": config["pools"]["target"],
        },
        "identifiability": {
            "parameters": len(spec),
            "rank": ident.rank,
            "identifiable": list(ident.identifiable_names),
            "eliminated": [{"name": e.name, "reason": e.reason, "condition_after": _finite(e.condition_after)} for e in ident.eliminated],
            "condition_before": _finite(ident.condition_before),
            "condition_after": _finite(ident.condition_after),
        },
        "selection": {
            name: {
                "history": sel.history.tolist(),
                "final_indices": sel.final_indices,
                "chosen_pool_rows": sel.chosen.tolist(),
                "predicted_target_rms_crb_mm": sel.predicted_target_rms["crb"] * MM,
                "predicted_target_rms_estimator_mm": sel.predicted_target_rms["estimator"] * MM,
            }
            for name, sel in study.selections.items()
        },
        "identification": {
            "noise_free": {
                "success": bool(study.noise_free.success),
                "status": study.noise_free.status.name,
                "iterations": int(study.noise_free.iterations),
                "max_relative_error_identifiable": float(noise_free_err.max()),
            },
        },
        "table1": table1,
        "headline": _calibration_tables(head) | {"predicted_rms_if_known_target_mm": _error_if_known(study, head)},
        "table4": index_table,
        "table5": table5,
        "table6": table6,
        "all_parameters_perturbed": _calibration_tables(study.all_parameters),
        "monte_carlo": monte_carlo,
        "monte_carlo_by_index": by_index_mc,
        "task_index": _task_index(study, settings, by_index_mc),
        "paper": paper,
    }


def _task_index(study: Study, settings: StudySettings, by_index_mc: dict) -> dict | None:
    """Index I against the headline index: predicted and achieved Ω_t RMS errors, the paired differences and test; None without I."""
    if INDEX_I not in study.selections or study.task_target_q is None:
        return None
    head = settings.selection_index
    predicted = {name: study.selections[name].predicted_target_rms for name in (head, INDEX_I)}
    out: dict = {
        "index": INDEX_I,
        "compared_with": head,
        "target_source": study.task_target_source,
        "target_configurations": int(study.task_target_q.shape[0]),
        "predicted_target_rms_crb_mm": {name: p["crb"] * MM for name, p in predicted.items()},
        "predicted_target_rms_estimator_mm": {name: p["estimator"] * MM for name, p in predicted.items()},
        "predicted_ratio_crb": _ratio(predicted[head]["crb"], predicted[INDEX_I]["crb"]),
        "predicted_ratio_estimator": _ratio(predicted[head]["estimator"], predicted[INDEX_I]["estimator"]),
    }
    if head == INDEX_I or by_index_mc["robots"] == 0:
        return out
    indices = by_index_mc["indices"]
    achieved = {name: indices[name]["target_rms_mean_mm"] for name in (head, INDEX_I)}
    differences = np.array(indices[head]["target_rms_minus_I_mm"])
    out |= {
        "achieved_target_rms_mean_mm": achieved,
        "achieved_ratio": _ratio(achieved[head], achieved[INDEX_I]),
        "paired_difference_mm": {
            "mean": float(differences.mean()),
            "std": float(differences.std(ddof=1)) if differences.size > 1 else None,
            "min": float(differences.min()),
            "max": float(differences.max()),
        },
        "robots_better_with_I": int(np.sum(differences > 0)),
    }
    tests = by_index_mc.get("paired_t_tests_target_vs_I", {}).get("tests", [])
    test = next((t for t in tests if t["group_a"] == head), None)
    out["paired_t_test"] = test
    # the issue's own question is this one comparison: judged alone at alpha, beside the test's Bonferroni flag over every index vs I
    out["planned_comparison_alpha"] = PLANNED_COMPARISON_ALPHA
    out["planned_comparison_significant"] = None if test is None or test["pvalue"] is None else bool(test["pvalue"] < PLANNED_COMPARISON_ALPHA)
    return out


def _ratio(numerator: float | None, denominator: float | None) -> float | None:
    """``numerator / denominator``, or None where either is missing or the denominator is 0."""
    if numerator is None or denominator is None or denominator == 0:
        return None
    return float(numerator / denominator)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _errors_columns(errors_before: Errors, errors_after: Errors, q_file: np.ndarray, columns: tuple[str, ...], predicted: dict[str, np.ndarray]) -> dict:
    out: dict = {c: q_file[:, k] for k, c in enumerate(columns)}
    for when, err in (("before", errors_before), ("after", errors_after)):
        for k, axis in enumerate("xyz"):
            out[f"{when}_E{axis}_mm"] = err.position[:, k] * MM
        out[f"{when}_position_mm"] = err.position_norm * MM
        out[f"{when}_force_N"] = err.force_norm
        out[f"{when}_torque_Nm"] = err.torque_norm
    out["predicted_rms_estimator_mm"] = predicted["estimator"] * MM
    out["predicted_rms_crb_mm"] = predicted["crb"] * MM
    return out


def write_study(study: Study, out_dir: Path) -> dict:
    """Write every file of the study into ``out_dir``; returns ``results.json``'s content."""
    out_dir.mkdir(parents=True, exist_ok=True)
    robot, settings = study.robot, study.settings
    spec, joints = robot.params, robot.joints
    head = study.headline
    free = np.asarray(study.identifiability.identifiable)
    files: dict = {"results": "results.json", "report_markdown": "report.md", "report_html": "report.html"}

    files["parameters"] = {
        "nominal": "params_nominal.json",
        "actual": "params_actual.json",
        "identified": "params_identified.json",
        "identified_noise_free": "params_identified_noise_free.json",
    }
    write_parameters(out_dir / "params_nominal.json", spec, robot.name, spec.nominal, description="nominal (paper Table 1)")
    write_parameters(out_dir / "params_actual.json", spec, robot.name, head.p_actual, description="simulated actual robot")
    write_parameters(
        out_dir / "params_identified.json", spec, robot.name, head.result.p,
        standard_errors=np.where(np.isin(np.arange(len(spec)), free), head.result.standard_errors, np.nan),
        description=f"identified with noise from the {settings.selection_index} selection; standard_errors from the solver's covariance",
    )
    write_parameters(out_dir / "params_identified_noise_free.json", spec, robot.name, study.noise_free.p, description="identified without noise")

    to_file = joints.to_si
    for pool in (study.whole, study.target):
        columns: dict = {c: pool.q[:, k] / to_file[k] for k, c in enumerate(joints.columns)}
        for k, c in enumerate(POSITION_COLUMNS):
            columns[c] = pool.position[:, k] * MM
        for k, c in enumerate(("alpha_deg", "beta_deg", "gamma_deg")):
            columns[c] = np.degrees(pool.orientation[:, k])
        columns["layer"] = pool.layer.tolist()
        write_table(out_dir / f"pool_{pool.name}.csv", columns, comments=[f"robot: {robot.name}", f"pool: {pool.name}, {len(pool)} configurations, tool pose at nominal parameters (world frame)"])
    files["pools"] = {"whole": "pool_whole.csv", "target": "pool_target.csv"}

    files["chosen"] = {}
    for name, sel in study.selections.items():
        columns = {"pool_row": sel.chosen.tolist()} | {c: study.whole.q[sel.chosen, k] / to_file[k] for k, c in enumerate(joints.columns)}
        value = sel.value
        write_table(out_dir / f"chosen_{name}.csv", columns, comments=[f"robot: {robot.name}", f"index: {name} = {value!r} (DETMAX, {len(sel.chosen)} of {len(study.whole)})"])
        files["chosen"][name] = f"chosen_{name}.csv"

    rest = np.setdiff1d(np.arange(len(study.whole)), head.chosen)
    write_table(out_dir / "errors_whole.csv", _errors_columns(head.before_whole, head.after_whole, study.whole.q[rest] / to_file, joints.columns, head.predicted_whole))
    write_table(out_dir / "errors_target.csv", _errors_columns(head.before_target, head.after_target, study.target.q / to_file, joints.columns, head.predicted_target))
    files["errors"] = {"whole": "errors_whole.csv", "target": "errors_target.csv"}

    paper = paper_values()
    index_name = settings.selection_index

    def errors_panels(where: str, label: str, before: Errors, after: Errors) -> tuple[dict[str, np.ndarray], dict[str, tuple[float, float]]]:
        titles = (f"{label} before calibration", f"{label} after calibration")
        marks = {title: (paper["table3"][where][when]["mean"], paper["table3"][where][when]["max"]) for title, when in zip(titles, ("before", "after"))}
        return {titles[0]: before.position_norm * MM, titles[1]: after.position_norm * MM}, marks

    robots = [head, *study.monte_carlo]  # the headline robot, then the Monte Carlo robots
    figs = {
        "index_history": figures.index_history({n: s.history for n, s in study.selections.items()}, out_dir / "fig4_index_history.png"),
        "pools": figures.pools(study.whole.position * MM, study.target.position * MM, study.whole.position[head.chosen] * MM, out_dir / "fig6_pools.png", index_name),
        "whole_errors": figures.error_histograms(*errors_panels("whole", "Ω_w", head.before_whole, head.after_whole), out_dir / "fig7_whole_errors.png"),
        "target_errors": figures.error_histograms(*errors_panels("target", "Ω_t", head.before_target, head.after_target), out_dir / "fig8_target_errors.png"),
        "predicted_vs_achieved": figures.predicted_vs_achieved(
            {where: np.array([_rms(getattr(c, f"predicted_{key}")["estimator"]) * MM for c in robots]) for where, key in (("Ω_t", "target"), ("Ω_w", "whole"))},
            {where: np.array([_rms(getattr(c, f"after_{key}").position_norm) * MM for c in robots]) for where, key in (("Ω_t", "target"), ("Ω_w", "whole"))},
            out_dir / "fig_predicted_vs_achieved.png",
        ),
    }
    levels = np.array(list(study.by_noise))
    if len(levels):
        figs["noise_levels"] = figures.noise_levels(
            levels,
            np.array([c.after_target.position_norm.mean() * MM for c in study.by_noise.values()]),
            np.array([_rms(c.after_target.position_norm) * MM for c in study.by_noise.values()]),
            np.array([_rms(c.predicted_target["estimator"]) * MM for c in study.by_noise.values()]),
            np.array([(paper["table6"].get(f"{lv:.1f}") or [np.nan])[0] for lv in levels]),
            out_dir / "fig_noise_levels.png",
        )
    if study.monte_carlo:
        figs["monte_carlo"] = figures.monte_carlo(
            np.array([_rms(c.after_target.position_norm) * MM for c in study.monte_carlo]),
            float(np.mean([_rms(c.predicted_target["estimator"]) for c in study.monte_carlo]) * MM),
            out_dir / "fig_monte_carlo.png",
        )
    files["figures"] = {key: path.name for key, path in figs.items()}

    results = json_safe(_results(study, settings, files))
    write_json(out_dir / "results.json", results)
    from wrenchcal.report.narrative import build_document

    document = build_document(results, figs)
    (out_dir / "report.md").write_text(document.to_markdown(), encoding="utf-8")
    (out_dir / "report.html").write_text(document.to_html(), encoding="utf-8")
    return results
