"""Identification Jacobians against high-accuracy finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from wrenchcal.robots.medrue import MedRUE


def richardson_jacobian(robot: MedRUE, q: np.ndarray, p: np.ndarray, column: int) -> tuple[np.ndarray, np.ndarray]:
    """Central differences with one Richardson step: error O(h^4), h = 1e-4 SI units."""
    def diff(h: float) -> tuple[np.ndarray, np.ndarray]:
        plus, minus = p.copy(), p.copy()
        plus[column] += h
        minus[column] -= h
        fp, fm = robot.forward(q, plus), robot.forward(q, minus)
        return (fp.wrench - fm.wrench) / (2 * h), (fp.position - fm.position) / (2 * h)

    h = 1e-4
    w1, x1 = diff(h)
    w2, x2 = diff(h / 2)
    return (4 * w2 - w1) / 3, (4 * x2 - x1) / 3


@pytest.mark.parametrize("at", ["nominal", "perturbed"])
def test_jacobians_match_finite_differences(medrue: MedRUE, valid_q, perturbed_params, at) -> None:
    p = medrue.params.nominal if at == "nominal" else perturbed_params
    q = valid_q[:25]
    result = medrue.jacobians(q, p)
    assert result.d_wrench.shape == (25, 6, 49) and result.d_position.shape == (25, 3, 49)
    worst = 0.0
    for column in range(49):
        dw, dx = richardson_jacobian(medrue, q, p, column)
        for analytic, numeric in ((result.d_wrench[:, :, column], dw), (result.d_position[:, :, column], dx)):
            scale = max(np.abs(numeric).max(), 1e-3 * np.abs(analytic).max(), 1e-12)
            worst = max(worst, np.abs(analytic - numeric).max() / scale)
    assert worst <= 1e-6, worst


def test_zero_columns_are_exactly_zero(medrue: MedRUE, valid_q) -> None:
    """Parameters that cannot act on the wrench have exactly zero wrench columns."""
    d = medrue.jacobians(valid_q).d_wrench
    for name in ("x0", "y0", "z0", "xT", "yT", "zT", "alphaT", "betaT", "gammaT", "d5", "dq1"):
        assert np.all(d[:, :, medrue.params.index[name]] == 0.0), name
    for name in ("dq2", "L11", "beta0", "alphaS", "m", "zG"):
        assert np.abs(d[:, :, medrue.params.index[name]]).max() > 1e-3, name
