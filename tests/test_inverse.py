"""Closed-form inverse kinematics: round trips and unreachable poses."""

from __future__ import annotations

import numpy as np
import pytest

from wrenchcal.robots.medrue import MedRUE, medrue_inverse
from wrenchcal.rotations import euler_xyz


def rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of the rotation a bᵀ, rad, for (N, 3, 3) stacks (robust for small angles)."""
    rel = a @ np.swapaxes(b, 1, 2)
    skew = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], axis=1)
    return np.arctan2(np.linalg.norm(skew, axis=1) / 2, (np.trace(rel, axis1=1, axis2=2) - 1) / 2)


@pytest.mark.parametrize("at", ["nominal", "perturbed"])
def test_fk_of_ik_is_identity_on_random_valid_poses(medrue: MedRUE, valid_q, perturbed_params, at) -> None:
    p = medrue.params.nominal if at == "nominal" else perturbed_params
    position = medrue.forward(valid_q, p).position
    rotation = medrue.tool_rotation(valid_q, p)
    inverse = medrue_inverse(medrue, position, rotation, p)
    assert inverse.reachable.all()
    again = medrue.forward(inverse.q, p)
    assert np.abs(again.position - position).max() <= 1e-9
    assert rotation_angle(medrue.tool_rotation(inverse.q, p), rotation).max() <= 1e-9


def test_ik_of_fk_recovers_the_joints(medrue: MedRUE, valid_q) -> None:
    """Valid configurations are on the working mode, so IK gives the same joints back."""
    inverse = medrue.inverse(medrue.forward(valid_q).position, medrue.tool_rotation(valid_q))
    np.testing.assert_allclose(inverse.q, valid_q, atol=1e-9)
    assert inverse.valid.all()


def test_sampled_poses_round_trip(medrue: MedRUE) -> None:
    """Poses drawn in Cartesian space: whatever IK calls valid, FK maps back to the pose."""
    rng = np.random.default_rng(3)
    n = 400
    position = np.column_stack([rng.uniform(0.0, 0.28, n), rng.uniform(0.0, 0.8, n), rng.uniform(-0.5, 0.4, n)])
    rotation = euler_xyz(rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-np.pi, np.pi, n))
    inverse = medrue.inverse(position, rotation)
    ok = inverse.valid
    assert 0.05 < ok.mean() < 0.95  # the test exercises both outcomes
    assert np.all(np.isnan(inverse.q[~inverse.reachable]))
    again = medrue.forward(inverse.q[ok])
    assert again.valid.all()
    assert np.abs(again.position - position[ok]).max() <= 1e-9
    assert rotation_angle(medrue.tool_rotation(inverse.q[ok]), rotation[ok]).max() <= 1e-9


def test_unreachable_pose_is_reported(medrue: MedRUE) -> None:
    far = np.array([[0.1, 5.0, 0.0]])  # 5 m away: no five-bar reaches it
    inverse = medrue.inverse(far, np.eye(3)[None])
    assert not inverse.reachable[0] and not inverse.valid[0]
    assert np.all(np.isnan(inverse.q[0]))
    # the bar G1G2 cannot point along -x0
    flipped = medrue.inverse(np.array([[0.1, 0.4, -0.2]]), euler_xyz(np.pi, 0.0, 0.0)[None])
    assert not flipped.reachable[0]


def test_ik_rejects_bad_shapes(medrue: MedRUE) -> None:
    with pytest.raises(ValueError, match="rotation must have shape"):
        medrue.inverse(np.zeros((2, 3)), np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="finite"):
        medrue.inverse(np.full((1, 3), np.nan), np.eye(3)[None])
