"""Time the calibration report's figures: the report without figures (the old report's work) and each figure.

Usage: ``python3 benchmarks/bench_calibration_report.py OUT.json`` where OUT.json was written by
``wrenchcal calibrate --out OUT.json`` (its ``_residuals.csv`` and ``_accuracy.csv`` beside it).
Prints CPU seconds (best of 3) per step and each figure's ratio to the report without figures.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from wrenchcal.io import read_table
from wrenchcal.report import calibration_figures as figures
from wrenchcal.report.calibration_report import build_calibration_document, figure_data
from wrenchcal.robots.base import WRENCH_COLUMNS


def best_of(step, repeats: int = 3) -> float:
    """Smallest CPU time of ``repeats`` runs of ``step()``, s."""
    times = []
    for _ in range(repeats):
        start = time.process_time()
        step()
        times.append(time.process_time() - start)
    return min(times)


def main(out: Path) -> None:
    document = json.loads(out.read_text())
    wrench = [f"{prefix}residual_{c}" for prefix in ("", "before_") for c in WRENCH_COLUMNS]
    numbers, texts, _ = read_table(out.with_name(out.stem + "_residuals.csv"), ["config_id", "samples", "dropped", *wrench, "chi2", "flagged", "used"], text_columns=("config_id", "flagged", "used"))
    residuals = {**numbers, **texts}
    numbers, texts, _ = read_table(out.with_name(out.stem + "_accuracy.csv"), ["workspace", "predicted_position_error_mm"], text_columns=("workspace",))
    accuracy = {**numbers, **texts}
    data = figure_data(document, residuals, accuracy)
    plain = best_of(lambda: build_calibration_document(document, "r.csv").to_html())
    steps = {
        "before_after": lambda: figures.before_after(data.quantity_labels, data.drawing_rms, data.calibrated_rms, data.tolerance_rms, data.quantity_units),
        "residuals": lambda: figures.residuals(data.config_ids, data.residual_after, data.residual_before, data.flagged),
        "parameters": lambda: figures.parameter_changes(data.parameter_keys, data.change, data.low, data.high, data.informed),
        "correlation": lambda: figures.correlation(data.parameter_keys, data.correlation),
        "accuracy": lambda: figures.predicted_accuracy(data.accuracy_mm),
    }
    print(f"report without figures (tables only): {plain:.3f} s CPU")
    total = 0.0
    for name, step in steps.items():
        seconds = best_of(step)
        total += seconds
        print(f"figure {name:13s} {seconds:.3f} s CPU  ({seconds / plain:.0f}x the tables)")
    print(f"all figures: {total:.3f} s CPU; {len(data.parameter_keys)} fitted entries, {len(data.config_ids)} configurations")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
