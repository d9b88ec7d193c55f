"""Sizing a recording for the accuracy the user needs (``plan --target-accuracy``).

For a number of poses ``n`` (DETMAX on O1, as ``plan``; on I or I_orient with
``plan --index I|I_orient``) and samples per pose ``s``, the predicted error of the calibrated robot is the posterior's
(:mod:`wrenchcal.verdict`): with ``A`` the information of one sample per pose
(``Jᵀ W J`` of the augmented model at the drawing, ``W`` the sensor's noise,
:class:`wrenchcal.simulate.RecordingModel`) and ``Λ`` the prior (the robot's
tolerances), ``Σ = (s A + Λ)⁻¹`` and the RMS error over the target workspace is
``sqrt(tr(M Σ))`` (``M`` the mean of ``JᵀJ`` of the tool position, or
orientation, over the target). The floor, what no number of poses or samples
reaches, keeps the prior on every direction gravity cannot see:
``Σ∞ = lim (t A + Λ)⁻¹``, ``t → ∞``; the parameters that contribute most to
``tr(M Σ∞)`` are the ones that stop a target below it.

The same posterior judges every design, whatever index chose it: besides the
index that sizes the plan, the table can carry the curve of another index for
comparison (``plan`` draws O1's beside I's or I_orient's), and index I's
design at ``s`` samples per pose minimises exactly this prediction
(:mod:`wrenchcal.task_criterion`), so its curve lies at or below O1's up to
DETMAX's local optima and to ``s`` differing from the samples it was designed
for (:data:`DESIGN_SAMPLES`).

The prediction assumes the sensor's noise is the only error (no deflection,
hysteresis, drift or cable): a real recording does worse, which the
calibration's own noise inflation and verdict then show.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from numpy.typing import NDArray

from wrenchcal.robots.base import Robot
from wrenchcal.scaling import scaled_inverse

if TYPE_CHECKING:
    from wrenchcal.task_criterion import TaskCriterion

Array = NDArray[np.float64]

#: Poses per pose-count step of the table (capped by the pool; at least enough to identify).
POSE_COUNTS: tuple[int, ...] = (10, 15, 20, 30, 45, 60, 90, 120)
#: Samples per pose tried.
SAMPLE_COUNTS: tuple[int, ...] = (1, 5, 20, 50, 100)
#: Samples per pose the I and I_orient designs of the table are made for (``simulate-recording``'s default).
DESIGN_SAMPLES = 50


@dataclass(frozen=True)
class SizingRow:
    """One (poses, samples) design: predicted RMS error and recording time.

    Attributes
    ----------
    n, samples : int
    predicted : float
        Predicted RMS error over the target, in the target's unit (mm or deg).
    recording_time_s : float
        Moves (ordered plan) plus, per pose, the settling wait and ``samples / rate``, s.
    index : str
        The index DETMAX chose the ``n`` poses by (``"O1"``, ``"I"``, ``"I_orient"``).
    """

    n: int
    samples: int
    predicted: float
    recording_time_s: float
    index: str = "O1"


@dataclass(frozen=True)
class Sizing:
    """The sizing table, its choice and its floor (:func:`size_recording`).

    Attributes
    ----------
    quantity, unit : str
        ``"position"``/``"mm"`` or ``"orientation"``/``"deg"``.
    target : float
    rows : tuple of SizingRow
        The sizing index's designs (:attr:`index`).
    choice : SizingRow or None
        The shortest recording of :attr:`rows` that reaches the target; None when none does.
    floor : float
        What no recording reaches (gravity's blind directions keep their prior), in ``unit``.
    limiting : tuple of (str, float)
        File keys of the parameters contributing most to the floor, with their share of ``floor²``.
    index : str
        The index whose designs size the plan.
    comparison : tuple of SizingRow
        Another index's designs on the same pool, target, noise and prior, for comparison (may be empty).
    """

    quantity: str
    unit: str
    target: float
    rows: tuple[SizingRow, ...]
    choice: SizingRow | None
    floor: float
    limiting: tuple[tuple[str, float], ...]
    index: str = "O1"
    comparison: tuple[SizingRow, ...] = ()

    def table_lines(self) -> list[str]:
        """The table ``plan --target-accuracy`` prints (the comparison index's after it)."""
        lines = [f"predicted RMS {self.quantity} error over the target workspace ({self.unit}), by poses and samples per pose; recording time in s"]
        for label, rows in ((f"DETMAX on {self.index}", self.rows), *([("for comparison, DETMAX on " + self.comparison[0].index, self.comparison)] if self.comparison else [])):
            lines.append(f"{label}:")
            lines.append(f"{'poses':>6s} {'samples':>8s} {'predicted':>10s} {'time_s':>8s}")
            for row in rows:
                mark = "  <- chosen" if row == self.choice else ""
                lines.append(f"{row.n:6d} {row.samples:8d} {row.predicted:10.4g} {row.recording_time_s:8.0f}{mark}")
        lines.append(f"floor (no recording gets below it: gravity cannot see these directions): {self.floor:.4g} {self.unit}")
        return lines

    def columns(self) -> dict[str, list[Any]]:
        """``<stem>_sizing.csv``: ``index, poses, samples, predicted_rms_<unit>, recording_time_s, chosen`` (every row, both indices)."""
        rows = (*self.rows, *self.comparison)
        return {
            "index": [row.index for row in rows],
            "poses": [row.n for row in rows],
            "samples": [row.samples for row in rows],
            f"predicted_rms_{self.unit}": [row.predicted for row in rows],
            "recording_time_s": [row.recording_time_s for row in rows],
            "chosen": [int(row == self.choice) for row in rows],
        }

    def limiting_text(self) -> str:
        """``dd1_mm (35%), …``."""
        return ", ".join(f"{key} ({share:.0%})" for key, share in self.limiting)


def _posterior_trace(m: Array, information: Array, precision: Array) -> float:
    """``tr(M (I + Λ)⁻¹)`` over the robot parameters ``(P, P)`` of an augmented ``(P + 6)`` information ``I``."""
    cov = scaled_inverse(information + np.diag(precision))
    p = m.shape[0]
    return float(np.sum(m * cov[:p, :p]))


def size_recording(
    robot: Robot,
    target: float,
    quantity: str,
    pool_q: Array,
    target_q: Array,
    free: NDArray[np.intp],
    blocks: Array,
    seed: int,
    *,
    index: str = "O1",
    compare: str | None = None,
    criteria: Mapping[str, TaskCriterion] | None = None,
) -> Sizing:
    """Predicted error against poses and samples per pose; the shortest recording that reaches ``target``.

    Parameters
    ----------
    robot : Robot
    target : float
        The accuracy wanted, mm (position) or deg (orientation).
    quantity : {"position", "orientation"}
    pool_q : ndarray, shape (N, n_joints)
        The pool Ω, SI.
    target_q : ndarray, shape (T, n_joints)
        The target workspace, SI.
    free : ndarray of int
        The identifiable entries of ``(p, bias)`` (what the plan is for).
    blocks : ndarray, shape (N, 6, k)
        Scaled Jacobian blocks of Ω on ``free`` (DETMAX's input for O1–O5).
    seed : int
        DETMAX's seed.
    index : str
        The index whose designs size the plan (default O1, as ``plan``).
    compare : str, optional
        Another index whose designs are predicted too (:attr:`Sizing.comparison`).
    criteria : mapping of str to TaskCriterion, optional
        For ``index`` or ``compare`` when it is I or I_orient: its criterion on
        these blocks and ``target_q`` (:func:`wrenchcal.task_criterion.task_criterion`).

    Raises
    ------
    InputError
        For orientation on a robot without a tool orientation Jacobian (the MedRUE).
    """
    from wrenchcal.cache import greedy_order
    from wrenchcal.calibrate import _prior_sigma, nominal_augmented_jacobian
    from wrenchcal.design import informative_rows
    from wrenchcal.errors import InputError
    from wrenchcal.plan import path_length, move_times, order_configurations, run_detmax
    from wrenchcal.robots.base import GravityRobot
    from wrenchcal.simulate import RecordingModel
    from wrenchcal.verdict import mean_information, quantity_jacobians

    nominal = robot.params.nominal
    jacobians = {name: (factor, jac) for name, _, factor, jac in quantity_jacobians(robot, target_q, nominal, "all")}
    if quantity not in jacobians:
        raise InputError(f"--target-accuracy in degrees needs a serial arm: {robot.name} has no tool-orientation model")
    factor, jac = jacobians[quantity]
    m = mean_information(jac) * factor**2
    precision = _prior_sigma(robot, nominal) ** -2.0
    model = RecordingModel()
    weights = 1.0 / np.asarray(model.sigma) ** 2
    minimum = len(free) // 2 + 1  # gravity gives about two independent equations per pose for the kinematics
    counts = sorted({max(c, minimum) for c in POSE_COUNTS if c <= len(pool_q)} | ({minimum} if minimum <= len(pool_q) else set()))
    speeds = robot.joint_speeds if isinstance(robot, GravityRobot) else None
    tasks = {} if criteria is None else dict(criteria)

    def curve(name: str) -> tuple[list[SizingRow], Array | None]:
        """Every (poses, samples) row of DETMAX on ``name``, and the information of one sample per pose of its largest design."""
        rows: list[SizingRow] = []
        largest = None
        crit = tasks.get(name)
        weighted, target, prior = (blocks, None, None) if crit is None else (crit.blocks, crit.target, crit.prior)
        design_blocks = informative_rows(weighted)  # once, not in each of the DETMAX runs below (a large pool's float32 blocks stay float32)
        greedy = greedy_order(design_blocks, counts[-1]) if counts else None  # every smaller n's greedy start is its prefix
        for n in counts:
            try:
                selection = run_detmax(design_blocks, n, name, seed, None, target, prior, greedy=greedy)
            except InputError:  # too few poses of this pool identify the parameters
                continue
            q = pool_q[np.asarray(selection.indices)]
            j = nominal_augmented_jacobian(robot, q)
            information = np.einsum("nip,i,niq->pq", j, weights, j)
            largest = information
            moves = 0.0
            if speeds is not None:
                moves = path_length(order_configurations(q, speeds), move_times(q, speeds))
            for samples in SAMPLE_COUNTS:
                predicted = math.sqrt(max(_posterior_trace(m, samples * information, precision), 0.0))
                rows.append(SizingRow(n, samples, predicted, moves + n * (model.settle + samples / model.rate), name))
        return rows, largest

    rows, information_max = curve(index)
    if information_max is None:
        raise InputError(f"--target-accuracy: no design of up to {counts[-1] if counts else 0} poses of the pool identifies the {len(free)} parameters")
    comparison = curve(compare)[0] if compare is not None else []
    reaching = [row for row in rows if row.predicted <= target]
    choice = min(reaching, key=lambda row: (row.recording_time_s, row.n)) if reaching else None
    # the floor: data on every direction the largest design sees, without limit (t A ≫ Λ there)
    t = 1e8 * float(np.max(precision)) / max(float(np.max(np.diag(information_max))), 1e-300)
    cov = scaled_inverse(t * information_max + np.diag(precision))
    p = m.shape[0]
    contributions = np.diag(cov[:p, :p] @ m)
    floor_sq = float(np.sum(contributions))
    order = np.argsort(-contributions)[:5]
    keys = robot.params.file_keys
    limiting = tuple((keys[k], float(contributions[k] / floor_sq)) for k in order if floor_sq > 0 and contributions[k] > 0.01 * floor_sq)
    unit = "mm" if quantity == "position" else "deg"
    return Sizing(quantity, unit, target, tuple(rows), choice, math.sqrt(max(floor_sq, 0.0)), limiting, index, tuple(comparison))
