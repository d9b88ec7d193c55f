"""Figures of the calibration report (``wrenchcal calibrate``): residuals, parameter changes, correlations, accuracy.

Every function takes arrays (computed by
:func:`wrenchcal.report.calibration_report.figure_data` from the files
``calibrate`` writes), draws one figure with matplotlib's Agg backend and
returns it as PNG bytes; nothing here computes a result and nothing here writes
a file (the caller writes the bytes atomically).
"""

from __future__ import annotations

import io
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

Array = NDArray[np.float64]

#: PNG metadata without a software version, so the files depend on the data only.
_METADATA = {"Software": None}

#: The prior's 95% band, in prior σ (a normal prior).
PRIOR_BAND = 1.96


def _margins(fig: plt.Figure, left: float, bottom: float, right: float = 0.2, top: float = 0.35, hspace: float = 0.1) -> None:
    """Fixed margins in inches (a tight layout would draw the figure once more: twice the time)."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height, hspace=hspace, wspace=0.45)


def _label_inches(labels: Sequence[str], fontsize: float) -> float:
    """About how long the longest of ``labels`` is at ``fontsize`` points, inches."""
    return 0.62 * fontsize / 72.0 * max((len(label) for label in labels), default=1) + 0.15


def _png(fig: plt.Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, metadata=_METADATA)
    plt.close(fig)
    return buffer.getvalue()


def _configuration_ticks(ax: plt.Axes, config_ids: Sequence[str]) -> None:
    """At most about 40 configuration ids as x tick labels."""
    step = max(1, len(config_ids) // 40)
    ticks = list(range(0, len(config_ids), step))
    ax.set_xticks(ticks)
    ax.set_xticklabels([config_ids[k] for k in ticks], rotation=90, fontsize=6)


def residuals(config_ids: Sequence[str], after: dict[str, Array], before: dict[str, Array] | None, flagged: NDArray[np.bool_]) -> bytes:
    """Composed residual of each configuration before and after calibration, force (N) and torque (N·m) panels.

    Parameters
    ----------
    config_ids : sequence of str, length n
        The configurations, in recording order.
    after, before : dict with ``"force"`` and ``"torque"``, each ndarray, shape (n,)
        ``|r|`` of the residual force (N) and torque (N·m) of the calibrated model
        and of the drawing model (None: not drawn).
    flagged : ndarray of bool, shape (n,)
        Configurations flagged as outliers (marked with a red cross and a band).
    """
    x = np.arange(len(config_ids))
    fig, axes = plt.subplots(2, 1, figsize=(11, 5.2), sharex=True)
    for ax, (group, unit) in zip(axes, (("force", "N"), ("torque", "N·m"))):
        for k in np.flatnonzero(flagged):
            ax.axvspan(k - 0.5, k + 0.5, color="tab:red", alpha=0.12, lw=0)
        if before is not None:
            ax.plot(x, before[group], "s", ms=4, color="tab:gray", label="before: drawing model, calibrated bias")
        ax.plot(x, after[group], "o", ms=4, color="tab:blue", label="after: calibrated model")
        if np.any(flagged):
            ax.plot(x[flagged], after[group][flagged], "x", ms=9, mew=2, color="tab:red", label="flagged as outlier (left out of the fit)")
        ax.set_yscale("log")
        ax.set_ylabel(f"|residual {group}| ({unit})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    _configuration_ticks(axes[1], config_ids)
    axes[1].set_xlabel("configuration (recording order)")
    _margins(fig, left=0.8, bottom=0.5 + _label_inches(config_ids, 6), right=2.5)
    axes[0].set_title("Residual of each configuration's mean wrench: measured − model", fontsize=9)
    return _png(fig)


def parameter_changes(keys: Sequence[str], change: Array, low: Array, high: Array, informed: NDArray[np.bool_]) -> bytes:
    """Calibrated − drawing value of each fitted entry with its 95% interval, in units of its prior σ.

    Parameters
    ----------
    keys : sequence of str, length k
        File keys of the fitted entries.
    change : ndarray, shape (k,)
        (calibrated − drawing) / prior σ.
    low, high : ndarray, shape (k,)
        The 95% interval's bounds, minus the drawing, over prior σ.
    informed : ndarray of bool, shape (k,)
        Entries the data informed (posterior σ below half the prior σ): blue; the rest grey.
    """
    y = np.arange(len(keys))[::-1]
    fig, ax = plt.subplots(figsize=(7.5, 1.8 + 0.16 * len(keys)))
    ax.axvspan(-PRIOR_BAND, PRIOR_BAND, color="tab:orange", alpha=0.15, lw=0, label="prior 95% (drawing ± 1.96 prior σ)")
    ax.axvline(0.0, color="k", lw=0.8)
    for mask, color, label in ((informed, "tab:blue", "informed by the data"), (~informed, "tab:gray", "prior only (the data barely inform it)")):
        if np.any(mask):
            ax.errorbar(change[mask], y[mask], xerr=[change[mask] - low[mask], high[mask] - change[mask]], fmt="o", ms=3, color=color, elinewidth=1.2, capsize=2, label=f"calibrated, 95% interval: {label}")
    ax.set_yticks(y)
    ax.set_yticklabels(keys, fontsize=6)
    ax.set_ylim(-1, len(keys))
    ax.set_xlabel("calibrated − drawing (in prior σ of each entry)")
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), title="Parameter changes: posterior 95% intervals against the prior", title_fontsize=9)
    _margins(fig, left=_label_inches(keys, 6) + 0.1, bottom=0.55, top=0.95)
    return _png(fig)


def correlation(keys: Sequence[str], matrix: Array) -> bytes:
    """The correlation matrix of the fitted entries as a heatmap (−1 … +1), ``matrix`` shape (k, k)."""
    fontsize = 6 if len(keys) <= 60 else 4
    label = _label_inches(keys, fontsize)
    side = min(9.0, 1.5 + 0.13 * len(keys))  # the heatmap's side, inches
    width, height = label + side + 1.3, label + side + 0.35
    fig = plt.figure(figsize=(width, height))
    ax = fig.add_axes((label / width, label / height, side / width, side / height))
    image = ax.imshow(matrix, cmap="RdBu_r", vmin=-1.0, vmax=1.0, interpolation="nearest", aspect="auto")
    ticks = list(range(len(keys)))
    ax.set_xticks(ticks)
    ax.set_xticklabels(keys, rotation=90, fontsize=fontsize)
    ax.set_yticks(ticks)
    ax.set_yticklabels(keys, fontsize=fontsize)
    cax = fig.add_axes(((label + side + 0.2) / width, label / height, 0.2 / width, side / height))
    fig.colorbar(image, cax=cax, label="correlation")
    ax.set_title("Correlation of the fitted entries (posterior)", fontsize=9)
    return _png(fig)


def predicted_accuracy(errors_mm: dict[str, Array]) -> bytes:
    """Histogram of the predicted position error per configuration, one series per workspace, mm (each shape (N,))."""
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    top = max(float(np.max(v)) for v in errors_mm.values())
    bins = np.linspace(0.0, top * 1.02, 50).tolist()
    for (label, errors), color in zip(errors_mm.items(), ("tab:blue", "tab:green", "tab:purple")):
        rms = float(np.sqrt(np.mean(errors**2)))
        ax.hist(errors, bins=bins, color=color, alpha=0.5, histtype="stepfilled", label=f"{label} ({len(errors)} configurations)")
        ax.axvline(rms, color=color, ls="--", lw=1.5, label=f"{label}: RMS {rms:.3g} mm")
    ax.set_xlabel("predicted tool position error after calibration (mm)")
    ax.set_ylabel("configurations")
    ax.legend(fontsize=7)
    ax.set_title("Predicted accuracy over the workspace (from the parameter covariance)", fontsize=9)
    _margins(fig, left=0.7, bottom=0.55)
    return _png(fig)


def before_after(labels: Sequence[str], drawing: Array, calibrated: Array, tolerance: Array, units: Sequence[str]) -> bytes:
    """Predicted RMS error of the drawing and of the calibrated robot per quantity (position, orientation, …), one panel each.

    Parameters
    ----------
    labels, units : sequence of str, length k
        Quantity names and their units (``mm``, ``deg``, ``N``, ``Nm``).
    drawing, calibrated, tolerance : ndarray, shape (k,)
        RMS over the target workspace of the drawing's error, of the calibrated
        robot's, and the error the tolerances allow, in ``units``.
    """
    fig, axes = plt.subplots(1, len(labels), figsize=(3.4 * len(labels), 3.2), squeeze=False)
    for k, ax in enumerate(axes[0]):
        values = [drawing[k], calibrated[k]]
        bars = ax.bar(["drawing", "calibrated"], values, color=["tab:gray", "tab:blue"])
        ax.bar_label(bars, fmt="%.3g", fontsize=8)
        ax.set_ylim(0.0, 1.18 * max(drawing[k], calibrated[k], tolerance[k]))
        ax.axhline(tolerance[k], color="tab:orange", ls="--", lw=1.2, label=f"tolerances allow {tolerance[k]:.3g}")
        ax.set_ylabel(f"predicted RMS {labels[k]} error ({units[k]})")
        ax.set_title(f"{labels[k]}: before / after", fontsize=9)
        ax.legend(fontsize=7)
    _margins(fig, left=0.75, bottom=0.4)
    return _png(fig)
