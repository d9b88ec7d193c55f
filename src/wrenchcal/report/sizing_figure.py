"""The sizing figure of ``plan --target-accuracy`` (``<stem>_sizing.png``): predicted error against poses, per index.

One line per index and samples per pose (:class:`wrenchcal.sizing.Sizing`'s rows,
the sizing index solid, the comparison index dashed), the target and the floor
as horizontal lines, the chosen recording marked. Draws with matplotlib's Agg
backend and returns PNG bytes; the caller writes them atomically.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from wrenchcal.sizing import Sizing, SizingRow  # noqa: E402

#: PNG metadata without a software version, so the file depends on the data only.
_METADATA = {"Software": None}


def sizing_png(sizing: Sizing) -> bytes:
    """Predicted RMS error over the target (``sizing.unit``, log scale) against poses, one line per index and samples per pose."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    samples = sorted({row.samples for row in sizing.rows})
    colours = plt.get_cmap("viridis")
    for style, rows in (("-", sizing.rows), ("--", sizing.comparison)):
        if not rows:
            continue
        for k, count in enumerate(samples):
            line: list[SizingRow] = [row for row in rows if row.samples == count]
            if not line:
                continue
            ax.plot(
                [row.n for row in line], [row.predicted for row in line], style, marker=".", lw=1.2,
                color=colours(k / max(len(samples) - 1, 1)), label=f"{line[0].index}, {count} samples/pose",
            )
    ax.axhline(sizing.target, color="tab:red", lw=1, label=f"target {sizing.target:g} {sizing.unit}")
    ax.axhline(sizing.floor, color="0.4", lw=1, ls=":", label=f"floor {sizing.floor:.3g} {sizing.unit}")
    if sizing.choice is not None:
        ax.plot([sizing.choice.n], [sizing.choice.predicted], "o", mfc="none", mec="tab:red", ms=10, label="chosen")
    ax.set_yscale("log")
    ax.set_xlabel("calibration poses")
    ax.set_ylabel(f"predicted RMS {sizing.quantity} error over the target ({sizing.unit})")
    ax.set_title(f"sizing: DETMAX on {sizing.index}" + (f" (dashed: {sizing.comparison[0].index})" if sizing.comparison else ""), fontsize=9)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, metadata=_METADATA)
    plt.close(fig)
    return buffer.getvalue()
