"""Figures of the study report (paper Figures 4, 6, 7, 8 and wrenchcal's own).

Every function takes arrays, draws one figure with matplotlib's Agg backend and
writes it as PNG; nothing here computes a result.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

Array = NDArray[np.float64]

#: PNG metadata without a software version, so the files depend on the data only.
_METADATA = {"Software": None}


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata=_METADATA)
    plt.close(fig)
    return path


def index_history(histories: dict[str, Array], path: Path) -> Path:
    """Figure 4: the observability index at every DETMAX iteration (one panel per index)."""
    fig, axes = plt.subplots(1, len(histories), figsize=(3.2 * len(histories), 3.0), squeeze=False)
    for ax, (name, history) in zip(axes[0], histories.items()):
        ax.plot(np.arange(len(history)), history, marker=".", lw=1)
        ax.set_title(name)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("index value (scaled Jacobian)")
    return _save(fig, path)


def pools(whole_mm: Array, target_mm: Array, chosen_mm: Array, path: Path) -> Path:
    """Figure 6: tool positions of Ω, Ω_t and the chosen calibration configurations, mm."""
    fig = plt.figure(figsize=(9, 4.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    step = max(1, len(whole_mm) // 4000)
    ax.scatter(*whole_mm[::step].T, s=1, alpha=0.3, label="Ω (whole)")
    ax.scatter(*chosen_mm.T, s=12, c="red", label="chosen")
    ax.scatter(*target_mm.T, s=4, c="green", label="Ω_t (target)")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.legend(loc="upper left", fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.scatter(whole_mm[::step, 1], whole_mm[::step, 2], s=1, alpha=0.3)
    ax2.scatter(target_mm[:, 1], target_mm[:, 2], s=4, c="green")
    ax2.scatter(chosen_mm[:, 1], chosen_mm[:, 2], s=12, c="red")
    ax2.set_xlabel("y (mm)")
    ax2.set_ylabel("z (mm)")
    ax2.set_title("side view (layers)")
    return _save(fig, path)


def error_histograms(panels: dict[str, Array], path: Path, xlabel: str = "composed position error (mm)") -> Path:
    """Figures 7–8: histograms of composed errors, one panel per entry."""
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.2), squeeze=False)
    for ax, (title, values) in zip(axes[0], panels.items()):
        ax.hist(values, bins=40, color="tab:blue", alpha=0.8)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("frequency")
    return _save(fig, path)


def predicted_vs_achieved(predicted_mm: Array, achieved_mm: Array, path: Path, title: str) -> Path:
    """Achieved composed error against the predicted (estimator) RMS error per configuration, mm."""
    fig, ax = plt.subplots(figsize=(4.5, 4.0))
    ax.scatter(predicted_mm, achieved_mm, s=2, alpha=0.4)
    top = float(max(np.max(predicted_mm), np.max(achieved_mm)))
    ax.plot([0, top], [0, top], "k--", lw=1, label="achieved = predicted RMS")
    ax.set_xlabel("predicted RMS error (mm)")
    ax.set_ylabel("achieved error, one robot (mm)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return _save(fig, path)


def noise_levels(levels_n: Array, mean_mm: Array, rms_mm: Array, predicted_rms_mm: Array, paper_mean_mm: Array, path: Path) -> Path:
    """Table 6 as a figure: target error against the force noise bound."""
    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    ax.plot(levels_n, mean_mm, "o-", label="wrenchcal, achieved mean (one robot)")
    ax.plot(levels_n, rms_mm, "d-", label="wrenchcal, achieved RMS (one robot)")
    ax.plot(levels_n, predicted_rms_mm, "s--", label="wrenchcal, predicted RMS")
    ax.plot(levels_n, paper_mean_mm, "^:", label="paper, Table 6 mean")
    ax.set_xlabel("force noise bound (N)")
    ax.set_ylabel("position error in Ω_t (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def monte_carlo(rms_mm: Array, predicted_rms_mm: float, path: Path) -> Path:
    """RMS target error of each Monte Carlo robot, with the predicted RMS."""
    fig, ax = plt.subplots(figsize=(4.8, 3.4))
    ax.hist(rms_mm, bins=max(5, len(rms_mm) // 2), alpha=0.8)
    ax.axvline(predicted_rms_mm, color="k", ls="--", label="predicted RMS (estimator covariance)")
    ax.set_xlabel("RMS position error in Ω_t, one robot (mm)")
    ax.set_ylabel("robots")
    ax.legend(fontsize=7)
    return _save(fig, path)
