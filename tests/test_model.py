"""MedRUE forward model: geometry, rotations, wrench, invariances, batching."""

from __future__ import annotations

import numpy as np
import pytest

from wrenchcal.robots.medrue import GRAVITY, MEDRUE_PARAMETERS, MedRUE
from wrenchcal.rotations import euler_xyz

IDX = MEDRUE_PARAMETERS.index


def test_parameter_registry_matches_design() -> None:
    assert len(MEDRUE_PARAMETERS) == 49
    assert MEDRUE_PARAMETERS.names[:8] == ("A1y", "A1z", "C1y", "C1z", "L11", "L12", "L13", "L14")
    nominal = MEDRUE_PARAMETERS.to_file_units(MEDRUE_PARAMETERS.nominal)
    assert nominal["m_kg"] == pytest.approx(0.365)
    assert nominal["alphaS_deg"] == pytest.approx(-67.512)
    assert nominal["zG_mm"] == pytest.approx(152.4)
    assert nominal["dq1_mm"] == nominal["d31_mm"] == nominal["d32_mm"] == 0.0


@pytest.mark.parametrize("use_perturbed", [False, True])
def test_anchors_map_back_to_their_coordinates(medrue: MedRUE, valid_q, perturbed_params, use_perturbed) -> None:
    """Eq. 10 with the corrected Eq. 11 maps the local anchors to (A_iy, A_iz), (C_iy, C_iz)."""
    p = perturbed_params if use_perturbed else medrue.params.nominal
    pts = medrue.points(valid_q, p)
    for i in (1, 2):
        for anchor in ("A", "C"):
            expected = [p[IDX[f"{anchor}{i}y"]], p[IDX[f"{anchor}{i}z"]]]
            np.testing.assert_allclose(pts[f"{anchor}{i}"][:, 1:], np.broadcast_to(expected, (len(valid_q), 2)), atol=1e-14)


def test_link_lengths_hold(medrue: MedRUE, valid_q, perturbed_params) -> None:
    pts = medrue.points(valid_q, perturbed_params)
    for i in (1, 2):
        for a, b, length in (("A", "B", "1"), ("B", "E", "2"), ("C", "D", "3"), ("D", "E", "4")):
            dist = np.linalg.norm(pts[f"{b}{i}"] - pts[f"{a}{i}"], axis=1)
            np.testing.assert_allclose(dist, perturbed_params[IDX[f"L{i}{length}"]], rtol=1e-12)
        # every point of five-bar i lies in its plane x = q1 + dq1 + (-1)^i d4i
        plane_x = valid_q[:, 0] + perturbed_params[IDX["dq1"]] + (-1) ** i * perturbed_params[IDX[f"d4{i}"]]
        for name in "ABCDE":
            np.testing.assert_allclose(pts[f"{name}{i}"][:, 0], plane_x, atol=1e-15)


def test_joint_angles_are_measured_at_their_anchors(medrue: MedRUE, valid_q) -> None:
    """q2 (+dq2) is the angle of A1→B1 from the local x axis C1→A1."""
    p = medrue.params.nominal.copy()
    p[IDX["dq2"]] = 0.01
    pts = medrue.points(valid_q, p)
    axis = pts["A1"] - pts["C1"]
    ab = pts["B1"] - pts["A1"]
    cos = np.sum(axis * ab, axis=1) / np.linalg.norm(axis, axis=1) / np.linalg.norm(ab, axis=1)
    np.testing.assert_allclose(cos, np.cos(valid_q[:, 1] + 0.01), atol=1e-12)


def test_rotations_orthonormal_and_wrist_axis_along_bar(medrue: MedRUE, valid_q, perturbed_params) -> None:
    r = medrue.wrist_rotation(valid_q, perturbed_params)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-13)
    pts = medrue.points(valid_q, perturbed_params)
    bar = pts["G2"] - pts["G1"]
    bar /= np.linalg.norm(bar, axis=1, keepdims=True)
    np.testing.assert_allclose(pts["wrist_x"], bar, atol=1e-13)
    for angles in ([0.3, -0.2, 1.1], [-2.0, 0.4, 3.0]):
        rot = euler_xyz(*angles)
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-15)


def test_gravity_wrench_magnitude_and_lever(medrue: MedRUE, valid_q, perturbed_params) -> None:
    p = perturbed_params
    w = medrue.forward(valid_q, p).wrench
    np.testing.assert_allclose(np.linalg.norm(w[:, :3], axis=1), p[IDX["m"]] * GRAVITY, rtol=1e-13)
    lever = np.array([p[IDX["xG"]] - p[IDX["xS"]], p[IDX["yG"]] - p[IDX["yS"]], p[IDX["zG"]] - p[IDX["zS"]]])
    rs = euler_xyz(p[IDX["alphaS"]], p[IDX["betaS"]], p[IDX["gammaS"]])
    lever_sensor = rs.T @ lever
    np.testing.assert_allclose(w[:, 3:], np.cross(lever_sensor, w[:, :3]), atol=1e-13)
    # the force is gravity seen from the sensor: R_sensor^world f_s = (0, 0, -m g)
    r_sensor = medrue.wrist_rotation(valid_q, p) @ rs
    world = np.einsum("nij,nj->ni", r_sensor, w[:, :3])
    np.testing.assert_allclose(world, np.broadcast_to([0, 0, -p[IDX["m"]] * GRAVITY], world.shape), atol=1e-13)


def _shifted(p: np.ndarray, changes: dict[str, float]) -> np.ndarray:
    out = p.copy()
    for name, delta in changes.items():
        out[IDX[name]] += delta
    return out


ANCHORS = [f"{a}{i}{c}" for i in (1, 2) for a in "AC" for c in "yz"]


def _rotate_anchors(p: np.ndarray, eps: float) -> np.ndarray:
    """All four anchors rotated about x0 by eps (y, z plane)."""
    out = p.copy()
    c, s = np.cos(eps), np.sin(eps)
    for i in (1, 2):
        for a in "AC":
            y, z = p[IDX[f"{a}{i}y"]], p[IDX[f"{a}{i}z"]]
            out[IDX[f"{a}{i}y"]], out[IDX[f"{a}{i}z"]] = c * y - s * z, s * y + c * z
    return out


def _scale_lengths(p: np.ndarray, factor: float) -> np.ndarray:
    out = p.copy()
    names = ANCHORS + [f"L{i}{k}" for i in (1, 2) for k in range(1, 5)] + ["d31", "d32", "d41", "d42"]
    for name in names:
        out[IDX[name]] *= factor
    return out


INVARIANCES = {
    "base translation": lambda p: _shifted(p, {"x0": 0.01, "y0": -0.02, "z0": 0.005}),
    "rotation about world z": lambda p: _shifted(p, {"alpha0": 0.02}),
    "tool frame": lambda p: _shifted(p, {"xT": 0.003, "yT": -0.002, "zT": 0.004, "alphaT": 0.02, "betaT": -0.01, "gammaT": 0.015}),
    "common anchor translation": lambda p: _shifted(p, {name: (0.004 if name.endswith("y") else -0.003) for name in ANCHORS}),
    "scale of both five-bars": lambda p: _scale_lengths(p, 1.01),
    "p_G and p_S together": lambda p: _shifted(p, {"xG": 0.002, "xS": 0.002, "yG": -0.001, "yS": -0.001, "zG": 0.003, "zS": 0.003}),
}


@pytest.mark.parametrize("name", sorted(INVARIANCES))
def test_wrench_invariances(medrue: MedRUE, valid_q, name) -> None:
    """DESIGN.md: these leave every wrench unchanged (at nominal, beta0 = gamma0 = 0)."""
    p = medrue.params.nominal
    changed = INVARIANCES[name](p)
    before, after = medrue.forward(valid_q, p), medrue.forward(valid_q, changed)
    scale = np.abs(before.wrench).max()
    np.testing.assert_allclose(after.wrench, before.wrench, rtol=0, atol=1e-12 * scale)
    if name != "p_G and p_S together":
        # ... while the tool position does change (these are not no-ops)
        assert np.abs(after.position - before.position).max() > 1e-5
    else:
        # moving the sensor frame moves the tool rigidly (the tool frame is given w.r.t. the sensor)
        np.testing.assert_allclose(np.linalg.norm(after.position - before.position, axis=1), np.sqrt(14) * 1e-3, rtol=1e-9)


def test_rotating_anchors_equals_gamma0(medrue: MedRUE, valid_q) -> None:
    """While alpha0 = beta0 = 0, rotating the anchors about x0 by eps acts as gamma0 += eps on the wrench."""
    p = medrue.params.nominal
    eps = 0.01
    by_anchors = medrue.forward(valid_q, _rotate_anchors(p, eps)).wrench
    by_gamma0 = medrue.forward(valid_q, _shifted(p, {"gamma0": eps})).wrench
    np.testing.assert_allclose(by_anchors, by_gamma0, rtol=0, atol=1e-12 * np.abs(by_gamma0).max())
    assert np.abs(by_gamma0 - medrue.forward(valid_q, p).wrench).max() > 1e-3


def test_parameters_that_matter_change_the_wrench(medrue: MedRUE, valid_q) -> None:
    """Guard against a vacuous invariance test: a joint offset does change the wrench."""
    p = medrue.params.nominal
    delta = np.abs(medrue.forward(valid_q, _shifted(p, {"dq2": 0.01})).wrench - medrue.forward(valid_q, p).wrench)
    assert delta.max() > 1e-3


@pytest.mark.parametrize("shape", [1, 7, 60])
def test_batched_equals_loop(medrue: MedRUE, valid_q, perturbed_params, shape) -> None:
    q = valid_q[:shape]
    batch = medrue.jacobians(q, perturbed_params)
    for k in range(shape):
        single = medrue.jacobians(q[k], perturbed_params)
        np.testing.assert_allclose(single.forward.wrench[0], batch.forward.wrench[k], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(single.forward.position[0], batch.forward.position[k], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(single.d_wrench[0], batch.d_wrench[k], rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(single.d_position[0], batch.d_position[k], rtol=1e-13, atol=1e-14)
    forward = medrue.forward(q, perturbed_params)
    np.testing.assert_allclose(forward.wrench, batch.forward.wrench, rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(forward.valid, batch.forward.valid)


def test_unassembled_configuration_is_flagged_not_silent(medrue: MedRUE) -> None:
    q = np.array([[0.0, 0.0, np.pi, 0.0, np.pi, 0.0], [0.0, 1.0, 2.0, 1.0, 2.0, 0.0]])
    # five-bar opened flat: |DB| = 2a + L1 + L3 > L2 + L4 cannot close
    q[0, 1], q[0, 2] = 0.0, np.pi
    result = medrue.forward(q)
    assert not result.assembled[0] and not result.valid[0]
    assert np.all(np.isnan(result.wrench[0]))
    assert result.assembled[1]


def test_limits_flag_configurations_outside_the_workspace(medrue: MedRUE, valid_q) -> None:
    q = valid_q[:5].copy()
    assert medrue.forward(q).valid.all()
    q[:, 0] = medrue.limits.joint_max[0] + 0.01
    result = medrue.forward(q)
    assert result.assembled.all() and not result.valid.any()


@pytest.mark.parametrize("bad", [np.zeros((3, 5)), np.full((2, 6), np.nan), np.zeros((2, 3, 6))])
def test_bad_joint_arrays_raise(medrue: MedRUE, bad) -> None:
    with pytest.raises(ValueError, match="q must"):
        medrue.forward(bad)


def test_bad_parameter_vector_raises(medrue: MedRUE, valid_q) -> None:
    with pytest.raises(ValueError, match=r"shape \(49,\)"):
        medrue.forward(valid_q, np.zeros(48))
