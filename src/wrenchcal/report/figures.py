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
    """Figure 4: the observability index at every DETMAX iteration (one panel per index, each with its own y label).

    ``histories`` maps an index name (``O1`` … ``O5``, or the task index ``I``)
    to its value after every iteration, shape (iterations + 1,), on the scaled
    Jacobian (dimensionless; for ``I`` the square root of the mean predicted TCP
    position variance in the scaled units, which DETMAX lowers).
    """
    fig, axes = plt.subplots(1, len(histories), figsize=(3.2 * len(histories), 3.0), squeeze=False)
    for ax, (name, history) in zip(axes[0], histories.items()):
        ax.plot(np.arange(len(history)), history, marker=".", lw=1)
        if name == "I":
            ax.set_title("DETMAX minimising I", fontsize=9)
            ax.set_ylabel("I = √φ of the chosen set (scaled)", fontsize=8)
        else:
            ax.set_title(f"DETMAX maximising {name}", fontsize=9)
            ax.set_ylabel(f"{name} of the chosen set (scaled Jacobian)", fontsize=8)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    return _save(fig, path)


def pools(whole_mm: Array, target_mm: Array, chosen_mm: Array, path: Path, index_name: str) -> Path:
    """Figure 6: tool positions of Ω, Ω_t and the calibration configurations DETMAX chose on ``index_name``, mm, each (N, 3)."""
    chosen_label = f"chosen by DETMAX on {index_name}"
    fig = plt.figure(figsize=(9, 4.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    step = max(1, len(whole_mm) // 4000)
    ax.scatter(*whole_mm[::step].T, s=1, alpha=0.3, label="Ω (whole)")
    ax.scatter(*chosen_mm.T, s=12, c="red", label=chosen_label)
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
    ax2.set_title(f"side view (layers); red: {chosen_label}", fontsize=9)
    return _save(fig, path)


def error_histograms(
    panels: dict[str, Array], paper: dict[str, tuple[float, float]], path: Path, xlabel: str = "composed position error (mm)"
) -> Path:
    """Figures 7–8: histograms of composed errors, one panel per entry, on the same axes.

    Parameters
    ----------
    panels : dict of str to ndarray, shape (N,)
        Panel title → errors (e.g. before and after calibration), mm.
    paper : dict of str to (float, float)
        Panel title → the paper's (mean, max) for that panel, mm, drawn as
        vertical lines beside this run's mean.
    path : Path
        PNG to write.
    xlabel : str
        Label of the shared x axis.
    """
    values = [np.asarray(v, dtype=float) for v in panels.values()]
    top = max([float(np.max(v)) for v in values] + [m for pair in paper.values() for m in pair])
    bins = np.linspace(0.0, top * 1.02, 61)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False, sharex=True, sharey=True)
    for ax, (title, errors) in zip(axes[0], zip(panels, values)):
        ax.hist(errors, bins=bins, color="tab:blue", alpha=0.8, label="wrenchcal, one robot")
        ax.axvline(float(np.mean(errors)), color="tab:blue", lw=1.5, label=f"wrenchcal mean {np.mean(errors):.3g} mm")
        if title in paper:
            mean, largest = paper[title]
            ax.axvline(mean, color="tab:red", ls="--", lw=1.5, label=f"paper mean {mean:g} mm")
            ax.axvline(largest, color="tab:red", ls=":", lw=1.5, label=f"paper max {largest:g} mm")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("configurations")
        ax.legend(fontsize=7)
    return _save(fig, path)


def predicted_vs_achieved(predicted_mm: dict[str, Array], achieved_mm: dict[str, Array], path: Path) -> Path:
    """Achieved against predicted RMS position error after calibration, one point per Monte Carlo robot, mm.

    Parameters
    ----------
    predicted_mm, achieved_mm : dict of str to ndarray, shape (K,)
        Series label (a workspace, e.g. ``"Ω_t"``) → each robot's RMS error
        predicted by the estimator's covariance, and achieved, mm.
    path : Path
        PNG to write.
    """
    fig, ax = plt.subplots(figsize=(4.8, 4.2))
    top = 0.0
    for (label, predicted), marker in zip(predicted_mm.items(), "os^"):
        achieved = achieved_mm[label]
        ax.scatter(predicted, achieved, s=22, marker=marker, alpha=0.8, label=f"{label} ({len(achieved)} robots)")
        top = max(top, float(np.max(predicted)), float(np.max(achieved)))
    ax.plot([0, top * 1.05], [0, top * 1.05], "k--", lw=1, label="achieved = predicted")
    ax.set_xlim(0, top * 1.05)
    ax.set_ylim(0, top * 1.05)
    ax.set_xlabel("predicted RMS error after calibration (mm)")
    ax.set_ylabel("achieved RMS error after calibration (mm)")
    ax.set_title("Monte Carlo robots: achieved vs predicted", fontsize=9)
    ax.grid(alpha=0.3)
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
