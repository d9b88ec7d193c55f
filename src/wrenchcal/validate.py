"""Accuracy before and after calibration (paper §4.3), and its physical limit.

For every validation configuration the *desired* position is computed with the
parameters the controller believes (nominal before calibration, identified after)
and the *actual* position with the actual parameters (simulation) or a
measurement; ``E = desired − actual`` and the composed error ``‖E‖`` (paper §4.3,
Loop 2). The wrench errors are computed the same way with Eq. 17.

The physical limit: with the covariance ``Σ_p`` of the identified parameters,
the first-order prediction of the position error at a configuration is
``Σ_x = J_x Σ_p J_xᵀ`` (3×3), with ``J_x = ∂position/∂p`` restricted to the
identified parameters. Its root-mean-square composed error is
``sqrt(trace Σ_x)``: the Cramér–Rao bound of the position accuracy when ``Σ_p``
is the inverse Fisher information (weights 1/σ, known σ) — no unbiased
calibration from the same data can do better on average.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from wrenchcal.robots.base import ForwardResult, Robot

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Errors:
    """Errors of a parameter set against the actual robot on validation configurations.

    Attributes
    ----------
    position : ndarray, shape (N, 3)
        Position error ``E_x, E_y, E_z`` (desired − actual), m.
    position_norm : ndarray, shape (N,)
        Composed position error, m.
    force_norm : ndarray, shape (N,)
        Composed force error ``‖f_desired − f_actual‖``, N.
    torque_norm : ndarray, shape (N,)
        Composed torque error, N·m.
    """

    position: Array
    position_norm: Array
    force_norm: Array
    torque_norm: Array


def errors_against(robot: Robot, q: Array, p_believed: Array, p_actual: Array) -> Errors:
    """Position and wrench errors of ``p_believed`` against ``p_actual`` at ``q`` (N, n_joints).

    Raises
    ------
    ValueError
        If a configuration cannot be assembled with either parameter set.
    """
    return errors_between(robot.forward(q, p_believed), robot.forward(q, p_actual))


def errors_between(believed: ForwardResult, actual: ForwardResult) -> Errors:
    """Errors of one forward evaluation against another at the same configurations.

    Lets a caller evaluate the actual robot once for several believed parameter sets.

    Raises
    ------
    ValueError
        If a configuration is not assembled in either.
    """
    bad = ~(believed.assembled & actual.assembled)
    if np.any(bad):
        raise ValueError(f"{int(np.count_nonzero(bad))} validation configuration(s) cannot be assembled")
    dx = believed.position - actual.position
    dw = believed.wrench - actual.wrench
    return Errors(dx, np.linalg.norm(dx, axis=1), np.linalg.norm(dw[:, :3], axis=1), np.linalg.norm(dw[:, 3:], axis=1))


def predicted_position_rms(
    robot: Robot, q: Array, p: Array, free: NDArray[np.intp], covariance: Array | dict[str, Array], chunk: int = 8192
) -> Array | dict[str, Array]:
    """First-order (Cramér–Rao) RMS composed position error at each configuration.

    Parameters
    ----------
    robot : Robot
    q : ndarray, shape (N, n_joints)
    p : ndarray, shape (P,)
        Parameters at which the position Jacobian is evaluated (the identified ones).
    free : ndarray of int, shape (k,)
        Indices of the identified parameters, in the order of ``covariance``.
    covariance : ndarray, shape (k, k), or dict of them
        Covariance of the identified parameters, SI; a dict evaluates several
        covariances on one Jacobian evaluation.
    chunk : int
        Configurations per Jacobian evaluation (bounds memory).

    Returns
    -------
    ndarray, shape (N,), or dict of them (same keys as ``covariance``)
        ``sqrt(trace(J_x Σ_p J_xᵀ))``, m.
    """
    covariances = covariance if isinstance(covariance, dict) else {"": covariance}
    for name, cov in covariances.items():
        if np.shape(cov) != (len(free), len(free)):
            label = f"covariance {name!r}" if name else "covariance"
            raise ValueError(f"{label} must have shape ({len(free)}, {len(free)}), got {np.shape(cov)}")
    out = {name: np.empty(q.shape[0]) for name in covariances}
    for start in range(0, q.shape[0], chunk):
        jx = robot.jacobians(q[start : start + chunk], p).d_position[:, :, free]  # (n, 3, k)
        for name, cov in covariances.items():
            out[name][start : start + chunk] = np.sqrt(np.sum((jx @ np.asarray(cov, dtype=float)) * jx, axis=(1, 2)))
    return out if isinstance(covariance, dict) else out[""]
