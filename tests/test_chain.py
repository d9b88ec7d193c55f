"""Serial chains from DH tables: poses against independent 4×4 products and pinocchio, exact Jacobians.

Independent references written here, not taken from ``chain.py``:

* standard DH ``A_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)`` and Craig's modified DH
  ``A_i = Rx(α_{i−1}) Tx(a_{i−1}) Rz(θ_i) Tz(d_i)`` as closed-form 4×4 matrices;
* the Franka Panda URDF of ``example-robot-data`` through pinocchio. Its frame
  ``panda_link8`` *is* the MDH flange ``Tz(107 mm)`` (constant transform: identity,
  checked to 1e-9); ``panda_hand`` adds a −45° rotation about z after it.
"""

from __future__ import annotations

import importlib.metadata
import math
from pathlib import Path

import numpy as np
import pytest

from wrenchcal.robots.chain import Chain, FixedTransform, Motion, dh_chain, evaluate_chain

from chain_helpers import DEG, MM, check_jacobian_fd, random_p, random_q

UR5E_A_MM = [0.0, -425.0, -392.2, 0.0, 0.0, 0.0]
UR5E_D_MM = [162.5, 0.0, 0.0, 133.3, 99.7, 99.6]
UR5E_ALPHA_DEG = [90.0, 0.0, 0.0, 90.0, -90.0, 0.0]

PANDA_A_MM = [0.0, 0.0, 0.0, 82.5, -82.5, 0.0, 88.0]
PANDA_D_MM = [333.0, 0.0, 316.0, 0.0, 384.0, 0.0, 0.0]
PANDA_ALPHA_DEG = [0.0, -90.0, 90.0, 90.0, -90.0, 90.0, 90.0]
PANDA_FLANGE_MM = 107.0
PANDA_LIMITS = [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)]


def ur5e_chain() -> Chain:
    rows = [(al * DEG, a * MM, 0.0, d * MM) for al, a, d in zip(UR5E_ALPHA_DEG, UR5E_A_MM, UR5E_D_MM)]
    return dh_chain(rows, "dh", limits=[(-2 * math.pi, 2 * math.pi)] * 6)


def panda_chain() -> Chain:
    rows = [(al * DEG, a * MM, 0.0, d * MM) for al, a, d in zip(PANDA_ALPHA_DEG, PANDA_A_MM, PANDA_D_MM)]
    flange = FixedTransform(np.eye(3), np.array([0.0, 0.0, PANDA_FLANGE_MM * MM]))
    return dh_chain(rows, "mdh", limits=PANDA_LIMITS, flange=flange)


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH ``Rz(θ) Tz(d) Tx(a) Rx(α)`` written out."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def mdh_matrix(alpha_prev: float, a_prev: float, theta: float, d: float) -> np.ndarray:
    """Craig's ``Rx(α_{i−1}) Tx(a_{i−1}) Rz(θ_i) Tz(d_i)`` written out."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha_prev), math.sin(alpha_prev)
    return np.array([[ct, -st, 0.0, a_prev],
                     [st * ca, ct * ca, -sa, -sa * d],
                     [st * sa, ct * sa, ca, ca * d],
                     [0.0, 0.0, 0.0, 1.0]])


def ur5e_reference(q: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    for i in range(6):
        t = t @ dh_matrix(q[i], UR5E_D_MM[i] * MM, UR5E_A_MM[i] * MM, UR5E_ALPHA_DEG[i] * DEG)
    return t


def panda_reference(q: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    for i in range(7):
        t = t @ mdh_matrix(PANDA_ALPHA_DEG[i] * DEG, PANDA_A_MM[i] * MM, q[i], PANDA_D_MM[i] * MM)
    flange = np.eye(4)
    flange[2, 3] = PANDA_FLANGE_MM * MM
    return t @ flange








# -- UR5e, standard DH ------------------------------------------------------------


def test_ur5e_zero_pose_known_flange():
    pose = evaluate_chain(ur5e_chain(), np.zeros((1, 6)), np.zeros(26))
    # by hand: x = a2 + a3, y = −(d4 + d6), z = d1 − d5; at q = 0 every Rz is the identity,
    # so R = Rx(Σα) = Rx(90°): flange z along −y0
    np.testing.assert_allclose(pose.translation[0], [-817.2 * MM, -232.9 * MM, 62.8 * MM], rtol=0, atol=1e-12)
    expected_rotation = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(pose.rotation[0], expected_rotation, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ur5e_reference(np.zeros(6))[:3, 3], pose.translation[0], rtol=0, atol=1e-12)


def test_ur5e_random_q_matches_independent_dh_product():
    chain = ur5e_chain()
    q = random_q(chain, 50, np.random.default_rng(1))
    pose = evaluate_chain(chain, q, np.zeros(len(chain.parameters)))
    for i in range(len(q)):
        ref = ur5e_reference(q[i])
        np.testing.assert_allclose(pose.rotation[i], ref[:3, :3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pose.translation[i], ref[:3, 3], rtol=0, atol=1e-12)


def test_ur5e_theta_offset_and_dtheta_add_to_q():
    rows = [(al * DEG, a * MM, 0.3 * (i + 1), d * MM) for i, (al, a, d) in enumerate(zip(UR5E_ALPHA_DEG, UR5E_A_MM, UR5E_D_MM))]
    chain = dh_chain(rows, "dh")
    q = random_q(chain, 5, np.random.default_rng(2))
    p = np.zeros(len(chain.parameters))
    dtheta = [k for k, par in enumerate(chain.parameters) if par.name.startswith("dtheta")]
    p[dtheta] = 0.01
    pose = evaluate_chain(chain, q, p)
    for i in range(len(q)):
        ref = ur5e_reference(q[i] + 0.3 * np.arange(1, 7) + 0.01)
        np.testing.assert_allclose(pose.rotation[i], ref[:3, :3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pose.translation[i], ref[:3, 3], rtol=0, atol=1e-12)


def test_ur5e_hayati_beta_exactly_for_joints_2_and_3():
    chain = ur5e_chain()
    betas = [par.name for par in chain.parameters if par.name.startswith("beta")]
    assert betas == ["beta2", "beta3"]
    assert len(chain.parameters) == 6 * 4 + 2
    assert {par.group for par in chain.parameters if par.name == "beta2"} == {"joint 2"}
    assert all(par.nominal == 0.0 for par in chain.parameters)


def test_ur5e_jacobian_matches_finite_differences():
    chain = ur5e_chain()
    rng = np.random.default_rng(3)
    check_jacobian_fd(chain, random_q(chain, 8, rng), random_p(chain, rng))


# -- Panda, modified DH ------------------------------------------------------------


def test_panda_matches_independent_mdh_product():
    chain = panda_chain()
    q = random_q(chain, 50, np.random.default_rng(4))
    pose = evaluate_chain(chain, q, np.zeros(len(chain.parameters)))
    for i in range(len(q)):
        ref = panda_reference(q[i])
        np.testing.assert_allclose(pose.rotation[i], ref[:3, :3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(pose.translation[i], ref[:3, 3], rtol=0, atol=1e-12)


def test_panda_has_no_hayati_beta():
    chain = panda_chain()
    assert not [par.name for par in chain.parameters if par.name.startswith("beta")]
    assert len(chain.parameters) == 7 * 4


def test_panda_jacobian_matches_finite_differences():
    chain = panda_chain()
    rng = np.random.default_rng(5)
    check_jacobian_fd(chain, random_q(chain, 8, rng), random_p(chain, rng))


def _panda_urdf() -> Path:
    robots = Path(str(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return robots / "panda_description" / "urdf" / "panda.urdf"


def test_panda_mdh_equals_urdf_link8_through_pinocchio():
    pin = pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin', test extra) is the independent reference")
    model = pin.buildModelFromUrdf(str(_panda_urdf()))
    data = model.createData()
    frame = model.getFrameId("panda_link8")
    chain = panda_chain()
    q = random_q(chain, 30, np.random.default_rng(6))
    pose = evaluate_chain(chain, q, np.zeros(len(chain.parameters)))
    for i in range(len(q)):
        qp = pin.neutral(model)
        for k in range(7):
            qp[model.joints[model.getJointId(f"panda_joint{k + 1}")].idx_q] = q[i, k]
        pin.framesForwardKinematics(model, data, qp)
        ref = data.oMf[frame]
        # constant transform between the MDH flange and panda_link8: identity
        np.testing.assert_allclose(pose.rotation[i], ref.rotation, rtol=0, atol=1e-9)
        np.testing.assert_allclose(pose.translation[i], ref.translation, rtol=0, atol=1e-9)
    # the URDF's hand frame is link8 turned by −45° about z (not part of the flange)
    hand = data.oMf[model.getFrameId("panda_hand")]
    rel = data.oMf[frame].inverse() * hand
    c = math.cos(-math.pi / 4)
    np.testing.assert_allclose(rel.rotation, [[c, -math.sin(-math.pi / 4), 0], [math.sin(-math.pi / 4), c, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(rel.translation, 0.0, atol=1e-12)


# -- dh_chain validation and structure ---------------------------------------------


def test_dh_chain_structure_and_names():
    chain = ur5e_chain()
    assert [j.name for j in chain.joints] == [f"q{i}" for i in range(1, 7)]
    assert all(j.kind == "angle" for j in chain.joints)
    motions = [s for s in chain.steps if isinstance(s, Motion)]
    assert [m.joint for m in motions if m.joint is not None] == list(range(6))
    names = [p.name for p in chain.parameters]
    assert names[:4] == ["dtheta1", "dd1", "da1", "dalpha1"]
    assert len(set(names)) == len(names)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rows": [(0.0, 0.0, 0.0)], "convention": "dh"},
        {"rows": [(0.0, 0.0, 0.0, 0.0)], "convention": "xyz"},
        {"rows": [(0.0, 0.0, 0.0, 0.0)], "convention": "dh", "limits": [(0, 1), (0, 1)]},
    ],
)
def test_dh_chain_rejects_bad_tables(kwargs):
    with pytest.raises(ValueError):
        dh_chain(**kwargs)


def test_batch_equals_loop():
    chain = panda_chain()
    rng = np.random.default_rng(7)
    q, p = random_q(chain, 10, rng), random_p(chain, rng)
    batch = evaluate_chain(chain, q, p, jacobian=True)
    for i in range(len(q)):
        one = evaluate_chain(chain, q[i], p, jacobian=True)
        np.testing.assert_allclose(one.rotation[0], batch.rotation[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(one.translation[0], batch.translation[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(one.omega[0], batch.omega[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(one.velocity[0], batch.velocity[i], rtol=0, atol=1e-15)
