"""What ``wrenchcal sweep`` writes: ``sweep.csv`` (the tidy table) and ``sweep.png`` (errors against n).

The figure has one panel per (samples, noise) pair; in each, against the number
of configurations ``n``, the mean over the robots whose calibration converged of
the achieved RMS TCP position error (solid, one line per index) and of the
predicted one (dashed, same colour), and the mean error of the drawing before
calibration (grey, dotted).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wrenchcal.io import write_table
from wrenchcal.report.figures import _save, plt
from wrenchcal.sweep import SweepResult


def _mean(rows: list[dict[str, object]], column: str) -> float:
    values = [v for v in (row[column] for row in rows) if isinstance(v, float)]  # empty cells (a failed calibration) left out
    return float(np.mean(values)) if values else float("nan")


def sweep_figure(result: SweepResult, path: Path) -> Path:
    """``sweep.png``: predicted and achieved RMS position error against n, one line per index, one panel per (samples, noise)."""
    grid = result.grid
    pairs = [(s, f) for s in grid.samples for f in grid.noise]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.4), squeeze=False)
    ns = sorted(grid.n)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (samples, noise) in zip(axes[0], pairs):
        cell_rows = [row for row in result.rows if row["samples"] == samples and row["noise"] == float(noise)]
        drawing = [_mean([r for r in cell_rows if r["n"] == n], "drawing_position_rms_mm") for n in ns]
        ax.plot(ns, drawing, color="0.5", ls=":", marker=".", label="drawing (before)")
        for k, index in enumerate(grid.indices):
            rows = [row for row in cell_rows if row["index"] == index and row["converged"]]
            colour = colours[k % len(colours)]
            ax.plot(ns, [_mean([r for r in rows if r["n"] == n], "achieved_position_rms_mm") for n in ns], color=colour, marker="o", label=f"{index} achieved")
            ax.plot(ns, [_mean([r for r in rows if r["n"] == n], "predicted_position_rms_mm") for n in ns], color=colour, ls="--", marker="x", label=f"{index} predicted")
        ax.set_title(f"{samples} samples, noise x{noise:g}: mean of {grid.robots} robots", fontsize=9)
        ax.set_xlabel("configurations n")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("RMS TCP position error over Ω_t, mm")
    axes[0][-1].legend(fontsize=7)
    return _save(fig, path)


def write_sweep(result: SweepResult, folder: Path) -> None:
    """Write ``sweep.csv`` and ``sweep.png`` into ``folder``."""
    write_table(folder / "sweep.csv", result.columns())
    sweep_figure(result, folder / "sweep.png")
