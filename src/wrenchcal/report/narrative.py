"""The words of the study report, built from ``results.json``'s content only.

Everything the report says is read from the results dictionary, so a reader of
``results.json`` can check every number in ``report.md``.
"""

from __future__ import annotations

from pathlib import Path

from wrenchcal.report.document import Document

#: Physical reason behind each kind of eliminated MedRUE parameter (docs/model.md, docs/identification.md).
INVARIANCE_TEXT = [
    ("no effect", "the gravity wrench depends on the kinematics only through the direction of gravity in the sensor frame: "
     "a translation of the base (`x0, y0, z0`), the linear guide offset `dq1`, `d5` (a shift of the wrist along its own x axis) "
     "and all tool-frame parameters (`xT … gammaT`) move or turn nothing the sensor can feel, and a rotation about the vertical "
     "(`alpha0` while `beta0 = gamma0 = 0`) leaves gravity where it is."),
    ("redundant: common anchor translation", "moving all four anchors `A_i, C_i` by the same (y, z) vector translates the "
     "whole mechanism: two combinations of the anchor coordinates are invisible."),
    ("redundant: scale", "scaling every length of both five-bars together with `d31, d32, d41, d42` keeps every angle: "
     "one combination of the lengths is invisible."),
    ("redundant: anchor rotation = gamma0", "rotating the four anchors about `x0` by ε acts exactly as `gamma0 += ε`."),
    ("redundant: bar length", "`d31, d32, d41, d42` reach the wrench only through the bar's x length `d41 + d42 − d31 − d32`: three of the four are invisible."),
    ("redundant: lever arm", "the torque depends on `p_G` and `p_S` only through `p_G − p_S`: three of the six are invisible."),
]


def _task_index_paragraph(doc: Document, results: dict) -> None:
    """Index I against the headline index (results.json ``task_index``): predicted, achieved, the paired test."""
    task = results.get("task_index")
    if task is None:
        return
    head, name = task["compared_with"], task["index"]
    crb, est = task["predicted_target_rms_crb_mm"], task["predicted_target_rms_estimator_mm"]
    source = "Ω_t" if task["target_source"] == "omega_t" else f"the {task['target_configurations']} configurations of `{task['target_source']}`"
    text = (
        f"**The task index {name}** (DETMAX minimising the mean predicted TCP position variance over {source}) against {head}: predicted Ω_t RMS "
        f"{_f(crb[name], 3)} mm against {_f(crb[head], 3)} mm (Cramér–Rao, {_f(task['predicted_ratio_crb'], 2)}× lower; estimator "
        f"{_f(est[name], 3)} against {_f(est[head], 3)} mm, {_f(task['predicted_ratio_estimator'], 2)}×)."
    )
    achieved = task.get("achieved_target_rms_mean_mm")
    if achieved is not None:
        diff = task["paired_difference_mm"]
        text += (
            f" Achieved on the same {results['monte_carlo_by_index']['robots']} Monte Carlo robots with the same noise: {_f(achieved[name], 3)} mm against "
            f"{_f(achieved[head], 3)} mm (mean of the per-robot Ω_t RMS, {_f(task['achieved_ratio'], 2)}×); per robot, {head} − {name} = "
            f"{_f(diff['mean'], 3)} ± {_f(diff['std'], 3)} mm, {task['robots_better_with_I']} of {results['monte_carlo_by_index']['robots']} robots better with {name}"
        )
        test = task.get("paired_t_test")
        if test is not None:
            verdict = "significant" if test["significant"] else "not significant"
            planned = "significant" if task["planned_comparison_significant"] else "not significant"
            text += (
                f"; paired t = {_f(test['t_stat'], 2)}, p = {test['pvalue']:.3g}: {planned} as the one planned comparison (α = {task['planned_comparison_alpha']:g}), "
                f"{verdict} at the Bonferroni level over every index against {name} ({results['monte_carlo_by_index']['paired_t_tests_target_vs_I']['bonferroni_alpha']:.3g})"
            )
        text += "."
    doc.paragraph(text)


def _f(value: object, digits: int = 4) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int,)):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _pm(spread: dict, digits: int = 3) -> str:
    if not spread or spread.get("mean") is None:
        return "–"
    std = spread.get("std")
    return f"{spread['mean']:.{digits}f} ± {std:.{digits}f}" if std is not None else f"{spread['mean']:.{digits}f}"


def build_document(results: dict, figures: dict[str, Path]) -> Document:
    """The study report as a :class:`Document` (rendered to Markdown and HTML by the caller)."""
    s = results["settings"]
    paper = results["paper"]
    head = results["headline"]
    mc = results["monte_carlo"]
    ident = results["identifiability"]
    doc = Document("wrenchcal — MedRUE self-calibration study (paper reproduction)")

    # -- summary --------------------------------------------------------------
    doc.heading("Summary")
    target_after = head["target"]["position_mm"]
    whole_after = head["whole"]["position_mm"]
    doc.paragraph(
        f"Simulated calibration of the MedRUE from its gravity wrench alone, as in Joubair et al. ({paper['source']}). "
        f"Pool Ω: {s['pool_size']} configurations; Ω_t: {s['target_size']}; {s['n_calibration']} calibration configurations chosen by "
        f"DETMAX on {s['selection_index']}; noise ±{s['noise']['force_bound_N']:g} N / ±{s['noise']['torque_bound_Nm']:g} N·m read as "
        f"{s['noise']['bound_sigmas']:g}σ bounds, {s['noise']['samples_per_configuration']} readings per configuration; "
        f"actual robot = nominal + uniform ±{s['parameter_errors']['length_mm']:g} mm / ±{s['parameter_errors']['angle_deg']:g}° errors on the "
        f"{s['parameter_errors']['which']} parameters; seed {results['seed']}."
        + (" **This is the --quick study** (smaller pool, fewer Monte Carlo robots): its numbers are not the full study's." if s["quick"] else "")
    )
    doc.table(
        ["figure (position error, mm)", "paper", "wrenchcal, one robot", f"wrenchcal, {mc['robots']} robots (mean ± std)", "predicted RMS (estimator)"],
        [
            ["Ω_t before, mean", _f(paper["table3"]["target"]["before"]["mean"]), _f(target_after["before"]["mean"]), _pm(mc["spread"]["target_before_mean_mm"]), "–"],
            ["Ω_t after, mean", _f(paper["table3"]["target"]["after"]["mean"]), _f(target_after["after"]["mean"]), _pm(mc["spread"]["target_after_mean_mm"]), _f(target_after["predicted_rms_estimator_mm"])],
            ["Ω_t after, max", _f(paper["table3"]["target"]["after"]["max"]), _f(target_after["after"]["max"]), _pm(mc["spread"]["target_after_max_mm"]), "–"],
            ["Ω_w after, mean", _f(paper["table3"]["whole"]["after"]["mean"]), _f(whole_after["after"]["mean"]), _pm(mc["spread"]["whole_after_mean_mm"]), _f(whole_after["predicted_rms_estimator_mm"])],
            ["Ω_w after, max", _f(paper["table3"]["whole"]["after"]["max"]), _f(whole_after["after"]["max"]), _pm(mc["spread"]["whole_after_max_mm"]), "–"],
        ],
        caption="Headline: composed position error before and after calibration (paper Table 3).",
    )
    ratio = target_after["after"]["mean"] / paper["table3"]["target"]["after"]["mean"]
    verdict = "The model does not reach the paper's figure." if ratio > 1.0 else "The model reaches the paper's figure."
    converged = head["identification"]["success"]
    agreement = target_after["after_rms_mm"] / target_after["predicted_rms_estimator_mm"] if target_after["predicted_rms_estimator_mm"] else float("inf")
    if not converged:
        physics = f"**The headline identification did not converge** ({head['identification']['message']}): its figures are not a calibration result."
    elif 0.5 <= agreement <= 2.0:
        physics = (
            f"The achieved RMS error ({target_after['after_rms_mm']:.3f} mm) is within a factor 2 of that prediction: the error is where "
            "the noise and the geometry put it, not a solver failure"
        )
    else:
        physics = f"The achieved RMS error ({target_after['after_rms_mm']:.3f} mm) differs from that prediction by a factor {agreement:.2f}: a single draw far in the tail, or a model problem to look into"
    known = head["predicted_rms_if_known_target_mm"]
    mass = next(row["nominal"] for row in results["table1"] if row["name"] == "m")
    doc.paragraph(
        f"**{verdict}** After calibration the mean error in the target workspace is "
        f"{target_after['after']['mean']:.3f} mm for this robot, {ratio:.2g}× the paper's {paper['table3']['target']['after']['mean']} mm, "
        f"and the estimator's own covariance predicts an RMS error of {target_after['predicted_rms_estimator_mm']:.3f} mm "
        f"(Cramér–Rao bound with the known noise: {target_after['predicted_rms_crb_mm']:.3f} mm). {physics} (noise-free identification recovers "
        f"the actual identifiable parameters to a relative error of {results['identification']['noise_free']['max_relative_error_identifiable']:.1e}). "
        f"Why: the wrench sees only the orientation of the tool, through a {mass * 9.81:.2f} N weight and noisy readings. Were the lengths "
        f"known exactly (measured on the parts), the predicted RMS error in Ω_t would fall from {known['all']:.3f} mm to "
        f"{known['lengths_known']:.3f} mm; were the angles known, to {known['angles_known']:.3f} mm. A common change of both "
        "five-bars moves the tool without tilting it; it shows in the wrench only through the small differences between the two five-bars "
        "(the bar G1G2 is 83 mm long against 400–520 mm links). The paper gives neither its joint limits nor its workspace, nor how it read "
        f"\"±1 N\"; its Table 1 keeps 29 parameters identifiable where this model's Jacobian has rank {ident['rank']}. No parameter of "
        "wrenchcal was tuned to approach the paper's numbers."
    )

    # -- decisions ------------------------------------------------------------
    doc.heading("Decisions (where the paper is silent or wrong)")
    doc.paragraph(
        "Model: Eq. 11 sign corrected; joints, tool part and γ as in `docs/model.md`; `m = 0.365 kg` (printed \"0.365 g\"). "
        f"Noise: \"±1 N, ±0.2 N·m\" read as {s['noise']['bound_sigmas']:g}σ bounds, σ = {s['noise']['sigma_force_N']:.4g} N per force axis and "
        f"{s['noise']['sigma_torque_Nm']:.4g} N·m per torque axis; Table 6 scales the torque bound with the force bound and reuses "
        "the headline's noise pattern at every level (common random numbers), so its rows differ by the noise level alone. "
        "Identification: the paper's scaled "
        f"Gauss–Newton ({'weighted by 1/σ' if s['weighted'] else 'unweighted'}), started at nominal, with step control "
        "(halving / damping) when a step would leave the region where the five-bars close or raise the cost."
    )
    limits = results["workspace"]["limits"]
    doc.table(["limit", "value"], [[key, str(value)] for key, value in limits.items()], caption="Workspace limits (medrue.toml; the paper gives none).")

    # -- pools ------------------------------------------------------------------
    doc.heading("Configuration pools (paper Figure 6)")
    whole = results["workspace"]["whole"]
    target = results["workspace"]["target"]
    doc.paragraph(
        f"Ω: {whole['configurations']} configurations, {whole['orientations_per_position']} orientations per position, layers at z = "
        f"{', '.join(f'{z:g}' for z in whole['layers_z_mm'])} mm, x ∈ {whole['x_mm']} mm, y ∈ {whole['y_mm']} mm, tool angles α ∈ {whole['alpha_deg']}°, "
        f"β ∈ {whole['beta_deg']}°, γ ∈ {whole['gamma_deg']}° (positions dropped for lack of a valid orientation: {whole['dropped_positions']}). "
        f"Ω_t: grid {target['grid']} in x ∈ {target['x_mm']}, y ∈ {target['y_mm']}, z ∈ {target['z_mm']} mm, probe down within α, β ∈ {target['alpha_deg']}°, "
        f"γ ∈ {target['gamma_deg']}°."
    )
    doc.figure(
        figures["pools"],
        f"Tool positions of Ω (blue), Ω_t (green) and the {s['n_calibration']} calibration configurations DETMAX chose on "
        f"{s['selection_index']} (red; the headline calibration's set).",
    )

    # -- identifiability ---------------------------------------------------------
    doc.heading("Identifiability (paper §4.1)")
    counts = paper["identifiable_counts"]
    eliminated = len(ident["eliminated"])
    if eliminated == counts["section_4_1_text_eliminated"]:
        count_verdict = f"wrenchcal's count agrees with the second: {eliminated} eliminated, {ident['rank']} identifiable."
    elif ident["rank"] == counts["section_3_text"]:
        count_verdict = f"wrenchcal's count agrees with the first: {ident['rank']} identifiable."
    else:
        count_verdict = f"wrenchcal's count agrees with neither: {eliminated} eliminated, {ident['rank']} identifiable."
    doc.paragraph(
        f"On the column-scaled wrench Jacobian of Ω, {len(ident['eliminated'])} of {ident['parameters']} parameters are eliminated "
        f"and {ident['rank']} are identifiable (condition number of the scaled Jacobian after elimination: {_f(ident['condition_after'], 1)}). "
        f"The paper gives two counts: {counts['section_3_text']} identifiable (§3, Table 1) and \"{counts['section_4_1_text_eliminated']} of "
        f"{counts['parameters_considered']} non-identifiable\" (§4.1). **{count_verdict}** The paper's Table 1 lists 46 parameters (it omits `dq1, d31, d32`) "
        "and stars 17 as non-identifiable: with the three omitted that is 20 eliminated and 29 identifiable. The anchors and lengths of the "
        "five-bars carry four exact redundancies (a common translation in y and in z, a rotation about x0 that equals `gamma0`, and a common "
        "scale), so four of them must go; Table 1 drops two (`C2y`, `L23`). The invariances below are exact in the model, and the algorithm "
        "finds them from the Jacobian alone, without a list."
    )
    doc.table(
        ["order", "parameter", "reason", "condition number after"],
        [[str(k + 1), e["name"], e["reason"], "∞ (still rank-deficient)" if e["condition_after"] is None else _f(e["condition_after"], 1)] for k, e in enumerate(ident["eliminated"])],
        caption="Eliminated parameters, in the order the algorithm removed them.",
    )
    doc.table(["invariance", "what it hides"], [[name, text] for name, text in INVARIANCE_TEXT], caption="The physical invariances behind the eliminations.")
    doc.paragraph("Identifiable: " + ", ".join(f"`{n}`" for n in ident["identifiable"]) + ".")

    # -- selection ---------------------------------------------------------------
    doc.heading("Selection of calibration configurations (DETMAX, paper Figure 4)")
    sel = results["selection"]
    doc.table(
        ["chosen on", "O1", "O2", "O3", "O4", "O5", "DETMAX iterations", "predicted Ω_t RMS, CRB (mm)", "estimator (mm)"],
        [[name] + [f"{v['final_indices'][k]:.4g}" for k in ("O1", "O2", "O3", "O4", "O5")] + [str(len(v["history"]) - 1)]
         + [_f(v["predicted_target_rms_crb_mm"], 3), _f(v["predicted_target_rms_estimator_mm"], 3)] for name, v in sel.items()],
        caption="Observability indices of each chosen set (scaled Jacobian of the identifiable parameters), and the RMS position error over Ω_t it predicts "
        "after calibration at the study's noise, before any robot is drawn (first order at nominal: Cramér–Rao bound, and the covariance of the "
        "unweighted least squares the study uses)" + (
            "; I is chosen by minimising the mean predicted TCP position variance over its targets, not by maximising an index." if "I" in sel else "."
        ),
    )
    doc.figure(figures["index_history"], "Each panel: the index DETMAX maximises (for I: minimises), at every iteration of that index's own selection (paper Figure 4).")

    # -- table 1 -----------------------------------------------------------------
    doc.heading("Parameters (paper Table 1)")
    rows = []
    for row in results["table1"]:
        pp = row["paper"]
        rows.append(
            [
                row["key"], "yes" if row["identifiable"] else "no", _f(row["nominal"], 3), _f(row["actual"], 3), _f(row["identified_noise_free"], 3),
                _f(row["identified"], 3), _f(row["standard_error"], 3),
                ("–" if pp is None else f"{pp[1]:.3f} / {pp[3]:.3f}" + (" *" if pp[4] else "")),
            ]
        )
    doc.table(
        ["parameter", "identifiable", "nominal", "actual", "identified, no noise", "identified, noise", "std. error", "paper actual / identified (* non-identifiable)"],
        rows,
        caption="Units: mm, deg, kg as in the key. The actual robot is a random draw; the paper's is another.",
    )

    # -- tables 2 and 3 -------------------------------------------------------------
    doc.heading("Accuracy before and after calibration (paper Tables 2–3, Figures 7–8)")
    for key, unit, table in (("force_N", "N", "table2"), ("torque_Nm", "N·m", "table2"), ("position_mm", "mm", "table3")):
        rows = []
        for where, label in (("whole", "Ω_w"), ("target", "Ω_t")):
            ours = head[where][key]
            if table == "table2":
                theirs = paper["table2"][where]
                paper_before, paper_after = theirs["before"][key], theirs["after"][key]
            else:
                paper_before, paper_after = paper["table3"][where]["before"], paper["table3"][where]["after"]
            for when, paper_row in (("before", paper_before), ("after", paper_after)):
                o = ours[when]
                rows.append([f"{label} {when}", _f(o["mean"]), _f(o["mean_percent_of_max"], 2), _f(o["max"]), _f(o["std"]),
                             f"{paper_row['mean']} / {paper_row['max']} / {paper_row['std']}"])
            imp = ours["improvement_percent"]
            rows.append([f"{label} improvement %", _f(imp["mean"], 2), "–", _f(imp["max"], 2), _f(imp["std"], 2), "–"])
        doc.table(["set", "mean", "mean % of max", "max", "std", "paper mean / max / std"], rows, caption=f"Composed {key.split('_')[0]} error ({unit}).")
    doc.paragraph(
        f"Predicted RMS position error after calibration (first order, from the covariance of the estimator used): Ω_w "
        f"{whole_after['predicted_rms_estimator_mm']:.3f} mm, Ω_t {target_after['predicted_rms_estimator_mm']:.3f} mm; achieved RMS: Ω_w "
        f"{whole_after['after_rms_mm']:.3f} mm, Ω_t {target_after['after_rms_mm']:.3f} mm. Cramér–Rao bound (best unbiased estimator from the "
        f"same data, weights 1/σ): Ω_w {whole_after['predicted_rms_crb_mm']:.3f} mm, Ω_t {target_after['predicted_rms_crb_mm']:.3f} mm."
    )
    shares = head["whole"]["position_shares_after"], head["target"]["position_shares_after"]
    doc.table(
        ["set", "below mean − 2·std (%)", "within (%)", "above mean + 2·std (%)", "paper below / within / above (%)"],
        [
            ["Ω_w after", _f(shares[0]["below_percent"], 2), _f(shares[0]["within_percent"], 2), _f(shares[0]["above_percent"], 2),
             f"{paper['distribution_shares']['whole']['below']} / {paper['distribution_shares']['whole']['within']} / {paper['distribution_shares']['whole']['above']}"],
            ["Ω_t after", _f(shares[1]["below_percent"], 2), _f(shares[1]["within_percent"], 2), _f(shares[1]["above_percent"], 2),
             f"– / {paper['distribution_shares']['target']['within']} / {paper['distribution_shares']['target']['above']}"],
        ],
        caption="Distribution of the position errors after calibration (paper §5). The paper's target shares are multiples of 1/420, not of 1/336.",
    )
    doc.figure(
        figures["whole_errors"],
        "Position errors in the whole workspace Ω_w before and after calibration, same axes (paper Figure 7); solid: this robot's mean, "
        "dashed and dotted: the paper's mean and max (Table 3).",
    )
    doc.figure(
        figures["target_errors"],
        "Position errors in the target workspace Ω_t before and after calibration, same axes (paper Figure 8); solid: this robot's mean, "
        "dashed and dotted: the paper's mean and max (Table 3).",
    )
    doc.figure(
        figures["predicted_vs_achieved"],
        f"Achieved against predicted RMS position error after calibration, one point per robot (the headline robot and the {mc['robots']} "
        "Monte Carlo robots), in Ω_t and Ω_w. The prediction is the first-order error of the estimator's covariance; points on the dashed line "
        "are robots whose error is where the noise and the geometry put it.",
    )

    # -- table 4 / 5 --------------------------------------------------------------------
    doc.heading("The five observability indices compared (paper Tables 4–5)")
    rows = []
    for where, label in (("whole", "Ω_w"), ("target", "Ω_t")):
        for name, v in results["table4"][where].items():
            pp = paper["table4"][where].get(name, {})
            rows.append([f"{label} {name}", _f(v["force_N"]["mean"]), _f(v["torque_Nm"]["mean"]), _f(v["position_mm"]["mean"]), _f(v["position_mm"]["max"]),
                         _f(v["position_mm"]["std"]), _f(v["predicted_rms_estimator_mm"]), "yes" if v["converged"] else "**no**",
                         " / ".join(str(x) for x in pp.get("position", [])) or "–"])
    doc.table(["set, index", "force mean (N)", "torque mean (N·m)", "position mean (mm)", "max", "std", "predicted RMS", "converged", "paper position mean / max / std"], rows,
              caption="The same simulated robot calibrated from each index's selection.")
    t5 = results["table5"]
    if "t_tests_paper_pairs" in t5:
        anova = t5["anova_whole"]
        doc.paragraph(
            f"One-way ANOVA of the Ω_w position errors across indices: F = {_f(anova['f_value'], 2)}, F critical = {_f(anova['f_critical'], 3)}, "
            f"p = {anova['pvalue']:.3g}: {'the null hypothesis of equal means is rejected' if anova['reject'] else 'equal means are not rejected'}. "
            "Caveat the paper does not make: the errors of one calibration at different configurations all come from one identified "
            "parameter vector, so they are not independent samples; these tests say that this draw's error distributions differ, "
            "not that one index is better in expectation. The paired Monte Carlo comparison below is the honest one."
        )
        rows = []
        for test in t5["t_tests_paper_pairs"]["tests"]:
            key = f"{test['group_a']} vs {test['group_b']}"
            pp = paper["table5"].get(key, {})
            rows.append([key, _f(test["t_stat"], 2), _f(test["t_critical_two_tail"], 4), f"{test['pvalue']:.3g}", "yes" if test["significant"] else "no",
                         f"{pp.get('t', '–')} / {pp.get('t_critical', '–')}"])
        doc.table(["pair", "t", "t critical (two-tail, uncorrected α)", "p", f"significant (Bonferroni, α/{t5['t_tests_paper_pairs']['n_tests']})", "paper t / t critical"], rows,
                  caption="Welch t-tests of the Ω_w position errors (paper Table 5).")
        rows = [
            [name, _f(v["statistic"], 4), (f"≤ {v['pvalue']:.3g}" if v["n_mc_samples"] and v["pvalue"] <= 1.0 / (v["n_mc_samples"] + 1) + 1e-15 else f"{v['pvalue']:.3g}"),
             v["pvalue_method"], "yes" if v["normal"] else "no"]
            for name, v in t5["normality_whole_first_2000"].items()
        ]
        doc.table(["index", "KS D", "p", "p-value method", "normal not rejected"], rows,
                  caption="Kolmogorov–Smirnov normality of the Ω_w position errors (first 2,000 configurations; Lilliefors Monte Carlo p-value). The paper reports all five Gaussian without showing the test.")

    mci = results["monte_carlo_by_index"]
    if mci["robots"] >= 2:
        tests = {t["group_b"]: t for t in mci.get("paired_t_tests_target", {}).get("tests", [])}
        rows = []
        for name, v in mci["indices"].items():
            t = tests.get(name)
            rows.append([name, _f(v["target_rms_mean_mm"], 3), _f(v["target_rms_std_mm"], 3), _f(v["whole_rms_mean_mm"], 3), f"{v['converged']}/{mci['robots']}",
                         "–" if t is None else f"{t['t_stat']:+.2f}", "–" if t is None else f"{t['pvalue']:.3g}", "–" if t is None else ("yes" if t["significant"] else "no")])
        doc.table(
            ["index", "Ω_t RMS, mean over robots (mm)", "std", "Ω_w RMS, mean (mm)", "converged", f"paired t vs {s['selection_index']}", "p", "significant (Bonferroni)"],
            rows,
            caption=f"The honest comparison (beyond the paper): {mci['robots']} simulated robots, each calibrated from every index's selection with the same noise; "
            f"paired t-tests of the per-robot Ω_t RMS error against {s['selection_index']} (t > 0: {s['selection_index']} has the larger error).",
        )

    _task_index_paragraph(doc, results)

    # -- table 6 ------------------------------------------------------------------------
    doc.heading("Measurement noise (paper Table 6)")
    rows = [[f"±{r['force_bound_N']:g} N / ±{r['torque_bound_Nm']:.3g} N·m", _f(r["position_mm"]["mean"]), _f(r["position_mm"]["max"]), _f(r["position_mm"]["std"]),
             _f(r["predicted_rms_estimator_mm"]), _f(r["predicted_rms_crb_mm"]), "yes" if r["converged"] else "**no**",
             " / ".join(str(x) for x in (r["paper"] or [])) or "–"] for r in results["table6"]]
    doc.table(["noise bound", "mean (mm)", "max", "std", "predicted RMS", "CRB RMS", "converged", "paper mean / max / std"], rows, caption=f"Ω_t position error after calibration, one robot, {s['selection_index']} selection.")
    if "noise_levels" in figures:
        doc.figure(figures["noise_levels"], "Ω_t position error against the force noise bound.")

    # -- all parameters --------------------------------------------------------------------
    doc.heading("Errors on all 49 parameters (beyond the paper)")
    allp = results["all_parameters_perturbed"]
    doc.paragraph(
        f"The paper perturbs only the parameters it identifies. Perturbing all 49 (the honest case for a real robot), the "
        f"parameters the wrench cannot see keep their errors: Ω_t mean error {allp['target']['position_mm']['before']['mean']:.3f} mm before, "
        f"{allp['target']['position_mm']['after']['mean']:.3f} mm after; Ω_w {allp['whole']['position_mm']['before']['mean']:.3f} → "
        f"{allp['whole']['position_mm']['after']['mean']:.3f} mm. A base translation, for instance, is invisible to gravity and stays a "
        "position error of its own size: gravity-only calibration must be completed by a few position references if absolute "
        "accuracy is needed."
    )

    # -- monte carlo ------------------------------------------------------------------------
    doc.heading(f"Monte Carlo over {mc['robots']} simulated robots (beyond the paper)")
    doc.paragraph(
        f"{mc['converged']} of {mc['robots']} identifications converged. "
        f"Ω_t after, mean error per robot: {_pm(mc['spread']['target_after_mean_mm'])} mm (min {_f(mc['spread']['target_after_mean_mm']['min'], 3)}, "
        f"max {_f(mc['spread']['target_after_mean_mm']['max'], 3)}); RMS per robot {_pm(mc['spread']['target_after_rms_mm'])} mm, "
        f"RMS over all robots {_f(mc['target_after_rms_pooled_mm'], 3)} mm, against a predicted RMS of "
        f"{_pm(mc['spread']['target_predicted_rms_estimator_mm'])} mm. Ω_w after, mean: {_pm(mc['spread']['whole_after_mean_mm'])} mm. "
        "One robot's figure is one draw from a wide distribution: the paper's single draw cannot carry four significant digits."
    )
    if "monte_carlo" in figures:
        doc.figure(figures["monte_carlo"], "RMS position error in Ω_t of each simulated robot, and the predicted RMS.")

    # -- files -------------------------------------------------------------------------------
    doc.heading("Files")
    files = results["files"]
    listing = [
        ["results.json", "every table above as data (schema in docs/results_schema.json)"],
        [", ".join(files["parameters"].values()), "parameter sets (forward's JSON convention; identified with standard errors)"],
        [", ".join(files["pools"].values()), "Ω and Ω_t: joints, nominal tool pose, layer"],
        [", ".join(files["chosen"].values()), "calibration configurations chosen by each index (pool_row = row of pool_whole.csv)"],
        [", ".join(files["errors"].values()), "per-configuration errors before/after and predicted RMS (recompute Tables 2–3, Figures 7–8)"],
        [", ".join(files["figures"].values()), "the figures"],
    ]
    doc.table(["file", "content"], listing)
    options = [f"--seed {results['seed']}"] + (["--quick"] if s["quick"] else [])
    options += [f"--monte-carlo {s['monte_carlo_robots']}"] if s["monte_carlo_robots"] != (3 if s["quick"] else 20) else []
    options += [f"--bound-sigmas {s['noise']['bound_sigmas']:g}"] if s["noise"]["bound_sigmas"] != 3 else []
    options += [f"--samples {s['noise']['samples_per_configuration']}"] if s["noise"]["samples_per_configuration"] != 100 else []
    options += ["--weighted"] if s["weighted"] else []
    options += [f"--method {s['method']}"] if s["method"] != "gauss-newton" else []
    options += [f"--errors-on {s['parameter_errors']['which']}"] if s["parameter_errors"]["which"] != "identifiable" else []
    doc.paragraph(
        f"Reproduce: `wrenchcal reproduce {' '.join(options)}`. The same seed gives the same files, byte for byte; "
        "stage times are printed on the terminal only, for that reason."
    )
    return doc
