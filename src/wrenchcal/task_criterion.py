r"""Index I and I_orient as the user's predicted error: the physical criterion DETMAX minimises.

A design's information about the parameters comes through the wrench rows,
each with its sensor noise: ``s`` samples per pose of a sensor with standard
deviation ``σ_a`` on axis ``a`` give the information ``s Σ_i J_iᵀ W J_i``,
``W = diag(σ⁻²)`` (:class:`wrenchcal.simulate.RecordingModel`). The robot's
tolerances are the prior ``θ ~ N(θ₀, Λ⁻¹)`` on every entry ``θ`` of the model
(``K`` entries: the robot's parameters, and for a plan the sensor bias too;
:func:`wrenchcal.calibrate._prior_sigma`, the prior ``calibrate`` fits with). The
posterior covariance is ``Σ = (s JᵀWJ + Λ)⁻¹`` and the mean square error of the
tool over the target configurations is ``tr(P̄ Σ)``, ``P̄`` the mean of ``PᵀP``
(``P``: the TCP position Jacobian, or the tool's angular Jacobian for I_orient):
exactly what ``plan --target-accuracy`` and the verdict predict (:mod:`wrenchcal.sizing`).

DETMAX works on the ``m`` identifiable (scaled) columns only. Over the pool every
column of the full Jacobian is a combination of them, ``J = J_free D⁻¹ T``
(``D`` the blocks' column scale; ``T`` ``m x K`` by least squares on a sample of
the pool: ``D`` on the free columns, zero on the columns the wrench cannot
see, the combination on the redundant ones), so the data see only
``ψ = T θ`` (scaled units), whose prior is ``N(Tθ₀, Γ)``, ``Γ = T Λ⁻¹ Tᵀ``.
Given ``ψ``, ``θ`` is normal with mean ``G ψ`` (``G = Λ⁻¹ Tᵀ Γ⁻¹``) and the
constant covariance ``R = Λ⁻¹ − Λ⁻¹ Tᵀ Γ⁻¹ T Λ⁻¹``, hence

.. math::

    \mathrm{tr}(\bar P \Sigma) = \mathrm{tr}\big(G^T \bar P G\, (M + \Gamma^{-1})^{-1}\big)
    + \mathrm{tr}(\bar P R), \qquad M = s \sum_i B_i^T W B_i,

``B_i`` the scaled blocks. With ``Γ = L Lᵀ`` (Cholesky) and the whitened blocks
``B_i' = W^{1/2} √s B_i L`` the first term is ``φ = tr(A (M' + I)⁻¹)``,
``A = Lᵀ Gᵀ P̄ G L``: index I's criterion with the unit prior
(:func:`wrenchcal.design.select_configurations` with ``target=A``,
``prior=ones``). ``√φ`` is the predicted RMS error of the tool over the target
that the recording can lower (mm, or deg for I_orient); the second term,
:attr:`TaskCriterion.floor`, is what no design changes (gravity's blind
directions keep their prior); :meth:`TaskCriterion.predicted_rms` is the whole,
``sqrt(φ + floor²)``.

O1–O5 stay the paper's: unweighted rows (N and N·m) on the scaled columns. A
common factor on every row changes no O1 choice (``det(c²M) = c^{2m} det M``),
but a ``W`` that weighs the force rows and the torque rows differently (the
recording model's σ differ by about 20x) does, so weighting them would change
the paper's O1 designs; the sizing evaluates every design, O1's included, with
the true ``W``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import InputError

if TYPE_CHECKING:
    from wrenchcal.jacobian import ScaledBlocks
    from wrenchcal.robots.base import Robot

Array = NDArray[np.float64]

#: Pool configurations sampled (evenly spaced) to express every column in the identifiable ones.
COMBINATION_SAMPLE = 2000


@dataclass(frozen=True)
class TaskCriterion:
    """Index I's or I_orient's weighted, whitened problem (:func:`task_criterion`).

    Attributes
    ----------
    index : {"I", "I_orient"}
    quantity, unit : str
        ``"position"``/``"mm"`` or ``"orientation"``/``"deg"``.
    blocks : ndarray, shape (N, r, m)
        The pool's blocks as DETMAX sees them: ``√s W^{1/2} B_i L`` (dimensionless).
    target : ndarray, shape (m, m)
        ``A``, unit² (``tr(A (M' + I)⁻¹)`` is the design's mean square error, unit²).
    prior : ndarray, shape (m,)
        The prior precision in the whitened parameters: ones.
    floor : float
        RMS error over the target no design of this pool changes, unit.
    transform : ndarray, shape (m, m)
        ``L``: whitened blocks are ``row_weight[:, None] * (scaled blocks @ L)``.
    row_weight : ndarray, shape (6,)
        ``√s / σ`` per wrench axis, 1/N and 1/(N·m).
    samples : int
        Samples per pose ``s``.
    sigma : ndarray, shape (6,)
        Sensor noise per axis, N and N·m.
    targets : int
        Target configurations averaged over.
    """

    index: str
    quantity: str
    unit: str
    blocks: Array = field(repr=False)
    target: Array = field(repr=False)
    prior: Array = field(repr=False)
    floor: float
    transform: Array = field(repr=False)
    row_weight: Array = field(repr=False)
    samples: int
    sigma: Array = field(repr=False)
    targets: int

    def rows(self, scaled: Array) -> Array:
        """Other configurations' scaled blocks ``(n, 6, m)`` (the pool's scale) as DETMAX sees them, ``(n, 6, m)``."""
        return self.row_weight[None, :, None] * (np.asarray(scaled, dtype=float) @ self.transform)

    def phi(self, indices: NDArray[np.intp]) -> float:
        """``φ = tr(A (M' + I)⁻¹)`` of the pool rows ``indices``, unit² (from scratch)."""
        stacked = np.asarray(self.blocks[np.asarray(indices)], dtype=float).reshape(-1, self.blocks.shape[2])
        return float(np.trace(np.linalg.solve(stacked.T @ stacked + np.diag(self.prior), self.target)))

    def predicted_rms(self, value: float) -> float:
        """The predicted RMS error over the target, unit, of a design whose index value is ``value = √φ``."""
        return math.sqrt(value**2 + self.floor**2)

    def as_dict(self, value: float) -> dict[str, Any]:
        """JSON-ready prediction of a design with index value ``value = √φ`` (keys carry the unit)."""
        u = self.unit
        return {
            "quantity": self.quantity,
            "unit": u,
            f"predicted_rms_{u}": self.predicted_rms(value),
            f"identified_rms_{u}": value,
            f"floor_rms_{u}": self.floor,
            "samples_per_pose": self.samples,
            "force_sigma_N": [float(v) for v in self.sigma[:3]],
            "torque_sigma_Nm": [float(v) for v in self.sigma[3:]],
            "prior": "tolerances",
            "target_configurations": self.targets,
        }

    def sentence(self, value: float) -> str:
        """``predicted RMS TCP position error over 336 targets: 1.23 mm (…)``: the plan's and select's comment line."""
        what = "TCP position" if self.quantity == "position" else "TCP orientation"
        return (
            f"predicted RMS {what} error over {self.targets} target configurations: {self.predicted_rms(value):.4g} {self.unit} "
            f"(identified part {value:.4g} {self.unit}, floor {self.floor:.4g} {self.unit}; {self.samples} samples per pose, "
            "simulate-recording's sensor noise, the robot's tolerances as prior)"
        )


def quantity_of(index: str) -> str:
    """``"position"`` for I, ``"orientation"`` for I_orient."""
    from wrenchcal.design import INDEX_I, INDEX_I_ORIENT

    if index == INDEX_I:
        return "position"
    if index == INDEX_I_ORIENT:
        return "orientation"
    raise ValueError(f"not a task index: {index!r}")


def target_jacobian(robot: Robot, index: str, q: Array, chunk: int = 8192) -> Array:
    """``P̄ = mean PᵀP`` over the targets ``q`` (T, n_joints) SI, every robot parameter, ``(P, P)`` SI (m² or rad² per SI unit²).

    Raises
    ------
    InputError
        I_orient on a robot that is not a serial arm (naming ``--index``).
    """
    from wrenchcal.design import INDEX_I_ORIENT
    from wrenchcal.robots.base import GravityRobot
    from wrenchcal.tool_orientation import tool_angular_jacobian

    nominal = robot.params.nominal
    refusal = f"--index {INDEX_I_ORIENT} is for serial arms (ur5e, panda, URDF/DH robot files): {robot.name} has no tool angular Jacobian; use --index I"
    if index == INDEX_I_ORIENT and not isinstance(robot, GravityRobot):
        raise InputError(refusal)
    total = np.zeros((len(robot.params), len(robot.params)))
    for start in range(0, q.shape[0], chunk):
        part = q[start : start + chunk]
        if index == INDEX_I_ORIENT:
            try:
                jac = tool_angular_jacobian(robot, part, nominal)  # type: ignore[arg-type]
            except ValueError:  # the MedRUE: no tool angular Jacobian of this form
                raise InputError(refusal) from None
        else:
            jac = robot.jacobians(part, nominal).d_position
        flat = jac.reshape(-1, jac.shape[2])
        total += flat.T @ flat
    return total / q.shape[0]


def task_criterion(
    robot: Robot,
    index: str,
    target_q: Array,
    scaled: ScaledBlocks,
    pool_q: Array,
    *,
    augmented: bool,
    sigma: Array | None = None,
    samples: int | None = None,
) -> TaskCriterion:
    """Index ``index``'s criterion over the targets ``target_q``, on the pool ``pool_q``'s scaled blocks.

    Parameters
    ----------
    robot : Robot
    index : {"I", "I_orient"}
    target_q : ndarray, shape (T, n_joints)
        Target configurations, SI, valid at nominal.
    scaled : ScaledBlocks
        The pool's scaled blocks (``free`` into the robot's parameters, or into
        ``(p, bias)`` with ``augmented``).
    pool_q : ndarray, shape (N, n_joints)
        The pool the blocks are of, SI.
    augmented : bool
        The blocks are of the recording model ``(p, bias)``
        (:func:`wrenchcal.cache.recording_scaled_blocks`: plans) rather than of the
        robot's parameters (:func:`wrenchcal.jacobian.analyse_pool`: select).
    sigma : ndarray, shape (6,), optional
        Sensor noise per wrench axis, N and N·m (default: ``simulate-recording``'s,
        :class:`wrenchcal.simulate.RecordingModel`).
    samples : int, optional
        Samples per pose (default: ``simulate-recording``'s, 50).

    Raises
    ------
    InputError
        I_orient on a robot that is not a serial arm; ``samples < 1``.
    """
    from wrenchcal.calibrate import _prior_sigma, nominal_augmented_jacobian
    from wrenchcal.simulate import RecordingModel

    model = RecordingModel()
    noise = np.asarray(model.sigma if sigma is None else sigma, dtype=float)
    count = model.samples if samples is None else int(samples)
    if count < 1:
        raise InputError(f"--samples {count}: give at least 1 sample per pose")
    if noise.shape != (6,) or not np.all(noise > 0):
        raise ValueError(f"sigma must be 6 positive noise levels; got {noise}")
    quantity = quantity_of(index)
    unit, factor = ("mm", 1e3) if quantity == "position" else ("deg", 180.0 / math.pi)
    p_bar = target_jacobian(robot, index, target_q) * factor**2
    n_params = len(robot.params)
    nominal = robot.params.nominal
    k = n_params + 6 if augmented else n_params
    precision = _prior_sigma(robot, nominal)[:k] ** -2.0
    full = np.zeros((k, k))
    full[:n_params, :n_params] = p_bar

    sample = pool_q[np.unique(np.linspace(0, len(pool_q) - 1, min(len(pool_q), COMBINATION_SAMPLE)).astype(np.intp))]
    if augmented:
        jac = nominal_augmented_jacobian(robot, sample).reshape(-1, n_params + 6)
    else:
        jac = robot.wrench_jacobians(sample, nominal)[1].reshape(-1, n_params)
    free, scale = scaled.free, scaled.scale
    combination = np.linalg.lstsq(jac[:, free] / scale, jac, rcond=None)[0]  # T (m, K): J = (J_free / D) T
    combination[:, free] = np.diag(scale)  # exact on the free columns: J_j = (J_j / D_j) D_j
    prior_cov = combination / precision  # T Λ⁻¹
    gamma = prior_cov @ combination.T
    gamma = 0.5 * (gamma + gamma.T)
    chol = cast(Array, np.linalg.cholesky(gamma))  # numpy's stubs widen float64 to floating
    gain = np.linalg.solve(gamma, prior_cov).T  # G = Λ⁻¹ Tᵀ Γ⁻¹ (K, m)
    weight = chol.T @ (gain.T @ full @ gain) @ chol
    residual = np.diag(1.0 / precision) - prior_cov.T @ np.linalg.solve(gamma, prior_cov)  # R
    floor_sq = max(float(np.sum(full * residual)), 0.0)

    row_weight = math.sqrt(count) / noise
    dtype = scaled.blocks.dtype if scaled.blocks.dtype == np.float32 else np.float64
    blocks = np.empty(scaled.blocks.shape, dtype=dtype)
    for start in range(0, len(blocks), 65536):
        part = np.asarray(scaled.blocks[start : start + 65536], dtype=float)
        blocks[start : start + 65536] = row_weight[None, :, None] * (part @ chol)
    return TaskCriterion(
        index=index, quantity=quantity, unit=unit, blocks=blocks, target=0.5 * (weight + weight.T), prior=np.ones(free.shape[0]),
        floor=math.sqrt(floor_sq), transform=chol, row_weight=row_weight, samples=count, sigma=noise, targets=len(target_q),
    )


def posterior_rms(robot: Robot, index: str, target_q: Array, design_q: Array, *, augmented: bool, sigma: Array | None = None, samples: int | None = None) -> float:
    """The predicted RMS error over ``target_q`` of calibrating on ``design_q`` (n, n_joints), unit: the full posterior, directly.

    ``sqrt(tr(P̄ Σ))`` with ``Σ = (s JᵀWJ + Λ)⁻¹`` over every entry of the model
    (the robot's parameters, with ``augmented`` the sensor bias too): the
    computation :mod:`wrenchcal.sizing` makes, with no reduction to the
    identifiable columns. :meth:`TaskCriterion.predicted_rms` of a design equals it.
    """
    from wrenchcal.calibrate import _prior_sigma, nominal_augmented_jacobian
    from wrenchcal.simulate import RecordingModel

    model = RecordingModel()
    noise = np.asarray(model.sigma if sigma is None else sigma, dtype=float)
    count = model.samples if samples is None else int(samples)
    factor = 1e3 if quantity_of(index) == "position" else 180.0 / math.pi
    n_params = len(robot.params)
    nominal = robot.params.nominal
    if augmented:
        jac = nominal_augmented_jacobian(robot, design_q)
    else:
        jac = robot.wrench_jacobians(design_q, nominal)[1]
    k = jac.shape[2]
    information = count * np.einsum("nip,i,niq->pq", jac, noise**-2.0, jac)
    precision = _prior_sigma(robot, nominal)[:k] ** -2.0
    from wrenchcal.scaling import scaled_inverse

    cov = scaled_inverse(information + np.diag(precision))
    p_bar = target_jacobian(robot, index, target_q) * factor**2
    return math.sqrt(max(float(np.sum(p_bar * cov[:n_params, :n_params])), 0.0))
