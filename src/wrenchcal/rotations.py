"""Rotation matrices in the paper's convention ``R(α, β, γ) = Rx(γ) Ry(β) Rz(α)`` (§2.2).

All functions are batched: angles of shape ``(...)`` give matrices ``(..., 3, 3)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def euler_xyz(alpha: Array | float, beta: Array | float, gamma: Array | float) -> Array:
    """``Rx(γ) Ry(β) Rz(α)`` for angles in rad; shape ``(..., 3, 3)``.

    The same operations as the value of :func:`euler_xyz_with_derivatives` (equal
    bit for bit), without the derivatives: a third of the cost.
    """
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    cg, sg = np.cos(gamma), np.sin(gamma)
    one, zero = np.ones_like(ca * cb * cg), np.zeros_like(ca * cb * cg)
    rz = _stack([[ca, -sa, zero], [sa, ca, zero], [zero, zero, one]])
    ry = _stack([[cb, zero, sb], [zero, one, zero], [-sb, zero, cb]])
    rx = _stack([[one, zero, zero], [zero, cg, -sg], [zero, sg, cg]])
    return rx @ ry @ rz


def euler_xyz_with_derivatives(
    alpha: Array | float, beta: Array | float, gamma: Array | float
) -> tuple[Array, Array, Array, Array]:
    """``R = Rx(γ) Ry(β) Rz(α)`` and ``∂R/∂α, ∂R/∂β, ∂R/∂γ``, each ``(..., 3, 3)``."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    cg, sg = np.cos(gamma), np.sin(gamma)
    one, zero = np.ones_like(ca * cb * cg), np.zeros_like(ca * cb * cg)
    rz = _stack([[ca, -sa, zero], [sa, ca, zero], [zero, zero, one]])
    ry = _stack([[cb, zero, sb], [zero, one, zero], [-sb, zero, cb]])
    rx = _stack([[one, zero, zero], [zero, cg, -sg], [zero, sg, cg]])
    drz = _stack([[-sa, -ca, zero], [ca, -sa, zero], [zero, zero, zero]])
    dry = _stack([[-sb, zero, cb], [zero, zero, zero], [-cb, zero, -sb]])
    drx = _stack([[zero, zero, zero], [zero, -sg, -cg], [zero, cg, -sg]])
    rxy = rx @ ry
    return rxy @ rz, rxy @ drz, rx @ dry @ rz, drx @ ry @ rz


def euler_xyz_angles(rotation: Array) -> tuple[Array, Array, Array]:
    """Angles ``(α, β, γ)`` in rad of ``R = Rx(γ) Ry(β) Rz(α)``, for ``|β| < π/2``.

    Parameters
    ----------
    rotation : ndarray, shape (..., 3, 3)

    Returns
    -------
    alpha, beta, gamma : ndarray, shape (...)
    """
    r = np.asarray(rotation, dtype=float)
    alpha = np.arctan2(-r[..., 0, 1], r[..., 0, 0])
    beta = np.arctan2(r[..., 0, 2], np.hypot(r[..., 0, 0], r[..., 0, 1]))
    gamma = np.arctan2(-r[..., 1, 2], r[..., 2, 2])
    return alpha, beta, gamma


def skew(v: Array) -> Array:
    """Cross-product matrix ``[v]×`` of vectors ``(..., 3)``; shape ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    zero = np.zeros_like(v[..., 0])
    return _stack([[zero, -v[..., 2], v[..., 1]], [v[..., 2], zero, -v[..., 0]], [-v[..., 1], v[..., 0], zero]])


def _stack(rows: list[list[Array]]) -> Array:
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def quaternion_from_rotation(rotation: Array) -> Array:
    """Unit quaternions ``(qw, qx, qy, qz)`` (scalar first, ``qw >= 0``) of rotations.

    Shepperd's method: the largest of ``qw², qx², qy², qz²`` is taken from the
    diagonal, the others from off-diagonal sums, so the result is accurate for
    every rotation (no division by a small number).

    Parameters
    ----------
    rotation : ndarray, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    r = np.asarray(rotation, dtype=float)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    squares = np.stack([1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22], axis=-1)
    pick = np.argmax(squares, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(squares, pick[..., None], axis=-1)[..., 0], 0.0)) * 2.0  # 4 |q_pick|
    d21, d02, d10 = r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]
    s01, s02, s12 = r[..., 0, 1] + r[..., 1, 0], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1]
    candidates = np.stack(
        [
            np.stack([s / 4.0, d21 / s, d02 / s, d10 / s], axis=-1),
            np.stack([d21 / s, s / 4.0, s01 / s, s02 / s], axis=-1),
            np.stack([d02 / s, s01 / s, s / 4.0, s12 / s], axis=-1),
            np.stack([d10 / s, s02 / s, s12 / s, s / 4.0], axis=-1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(candidates, pick[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def rotation_angle(rotation: Array) -> Array:
    """Angle of each rotation (N, 3, 3), rad, accurate for small angles."""
    quat = quaternion_from_rotation(rotation)
    return 2.0 * np.arctan2(np.linalg.norm(quat[:, 1:], axis=1), np.abs(quat[:, 0]))
