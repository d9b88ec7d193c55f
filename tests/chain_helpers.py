"""Helpers shared by the chain and URDF tests: random joints and parameters, cross-product matrices."""

from __future__ import annotations

import math

import numpy as np

from wrenchcal.robots.chain import Chain, evaluate_chain

MM, DEG = 1e-3, math.pi / 180.0


def random_q(chain: Chain, count: int, rng: np.random.Generator) -> np.ndarray:
    """Joints within limits; continuous joints over ±3π (beyond ±π)."""
    lo = np.array([j.lower if math.isfinite(j.lower) else -3 * math.pi for j in chain.joints])
    hi = np.array([j.upper if math.isfinite(j.upper) else 3 * math.pi for j in chain.joints])
    return rng.uniform(lo, hi, size=(count, len(chain.joints)))


def random_p(chain: Chain, rng: np.random.Generator) -> np.ndarray:
    """Non-zero parameter errors, ±2 mm on lengths and ±1° on angles."""
    scale = np.array([2 * MM if p.kind == "length" else 1 * DEG for p in chain.parameters])
    return rng.uniform(-1.0, 1.0, size=scale.shape) * scale


def skew(w: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[w]×`` (..., 3, 3) of vectors (..., 3)."""
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return out


def check_jacobian_fd(chain: Chain, q: np.ndarray, p: np.ndarray, step: float = 1e-6, tol: float = 1e-7) -> None:
    """Twist Jacobian against central differences: ∂R/∂p_k = [ω_k]× R, ∂t/∂p_k = v_k."""
    pose = evaluate_chain(chain, q, p, jacobian=True)
    assert pose.omega is not None and pose.velocity is not None
    assert pose.omega.shape == pose.velocity.shape == (len(q), 3, len(p))
    for k in range(len(p)):
        e = np.zeros_like(p)
        e[k] = step
        plus, minus = evaluate_chain(chain, q, p + e), evaluate_chain(chain, q, p - e)
        d_rot = (plus.rotation - minus.rotation) / (2 * step)
        d_t = (plus.translation - minus.translation) / (2 * step)
        predicted = skew(pose.omega[:, :, k]) @ pose.rotation
        scale = max(1.0, float(np.abs(d_rot).max()), float(np.abs(d_t).max()))
        assert np.abs(d_rot - predicted).max() <= tol * scale, chain.parameters[k].name
        assert np.abs(d_t - pose.velocity[:, :, k]).max() <= tol * scale, chain.parameters[k].name
