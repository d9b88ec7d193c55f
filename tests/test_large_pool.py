"""Large pools: the bounded-memory analysis (jacobian.analyse_large_pool) equals analyse_pool, and the
faster pool generation and Jacobians equal the straightforward code they replace, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from wrenchcal import workspace
from wrenchcal.design import select_configurations
from wrenchcal.jacobian import _TriangularFactor, analyse_large_pool, analyse_pool
from wrenchcal.robots import get_robot, medrue
from wrenchcal.rotations import euler_xyz, euler_xyz_with_derivatives
from wrenchcal.workspace import make_pools, pool_generator


@pytest.mark.parametrize("name", ["medrue", "ur5e"])
def test_chunked_float32_analysis_equals_the_whole_pool_analysis(name: str) -> None:
    robot = get_robot(name)
    whole, _ = make_pools(robot, 600, np.random.default_rng(0))
    ident, blocks = analyse_pool(robot, whole)
    big_ident, big_blocks = analyse_large_pool(robot, whole.q, chunk=250)
    assert big_ident.identifiable_names == ident.identifiable_names
    assert [e.name for e in big_ident.eliminated] == [e.name for e in ident.eliminated]
    assert [e.reason for e in big_ident.eliminated] == [e.reason for e in ident.eliminated]
    assert big_ident.rank == ident.rank
    np.testing.assert_allclose(big_ident.condition_after, ident.condition_after, rtol=1e-8)
    np.testing.assert_allclose(big_ident.singular_values, ident.singular_values, rtol=1e-8)
    assert big_blocks.blocks.dtype == np.float32
    np.testing.assert_array_equal(big_blocks.free, blocks.free)
    np.testing.assert_allclose(big_blocks.scale, blocks.scale, rtol=1e-12)
    np.testing.assert_allclose(big_blocks.blocks, blocks.blocks, rtol=2e-6, atol=2e-6 * np.abs(blocks.blocks).max())
    # DETMAX on the float32 blocks: the same O1 within float32 rounding of the blocks
    single = select_configurations(big_blocks.blocks, 15, "O1")
    double = select_configurations(blocks.blocks, 15, "O1")
    assert single.value == pytest.approx(double.value, rel=1e-5)


def test_a_probe_that_misses_the_identifiable_set_costs_a_second_pass_not_a_wrong_analysis(monkeypatch: pytest.MonkeyPatch) -> None:
    """One configuration identifies at most six parameters: the pass's guess is wrong, the result is not."""
    import wrenchcal.jacobian as jacobian

    robot = get_robot("ur5e")
    whole, _ = make_pools(robot, 400, np.random.default_rng(1))
    ident, blocks = analyse_pool(robot, whole)
    monkeypatch.setattr(jacobian, "PROBE_CONFIGURATIONS", 1)
    calls: list[tuple[int, int]] = []
    big_ident, big_blocks = analyse_large_pool(robot, whole.q, chunk=150, progress=lambda done, total: calls.append((done, total)))
    assert big_ident.identifiable_names == ident.identifiable_names
    np.testing.assert_array_equal(big_blocks.free, blocks.free)
    np.testing.assert_allclose(big_blocks.blocks, blocks.blocks, rtol=2e-6, atol=2e-6 * np.abs(blocks.blocks).max())
    assert calls == [(150, 400), (300, 400), (400, 400), (550, 800), (700, 800), (800, 800)]  # the second pass shows
    monkeypatch.setattr(jacobian, "PROBE_CONFIGURATIONS", 400)
    calls.clear()
    analyse_large_pool(robot, whole.q, chunk=150, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(150, 400), (300, 400), (400, 400)]  # a probe that hits: one pass


def test_a_probe_that_removed_the_other_of_two_nearly_equivalent_columns_costs_no_second_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    """A probe of 10 configurations keeps gammaS where the pool keeps dalpha6: the pass kept both, one pass suffices."""
    import wrenchcal.jacobian as jacobian

    robot = get_robot("ur5e")
    whole, _ = make_pools(robot, 600, np.random.default_rng(1))
    ident, blocks = analyse_pool(robot, whole)
    monkeypatch.setattr(jacobian, "PROBE_CONFIGURATIONS", 10)
    probes: list[tuple[str, ...]] = []
    original = jacobian.robot_identifiability
    monkeypatch.setattr(jacobian, "robot_identifiability", lambda *args: probes.append(original(*args).identifiable_names) or original(*args))
    calls: list[tuple[int, int]] = []
    big_ident, big_blocks = analyse_large_pool(robot, whole.q, chunk=250, progress=lambda done, total: calls.append((done, total)))
    assert "dalpha6" in ident.identifiable_names and "dalpha6" not in probes[0]  # the probe's guess differs from the pool's set
    assert calls == [(250, 600), (500, 600), (600, 600)]  # one pass
    assert big_ident.identifiable_names == ident.identifiable_names
    np.testing.assert_array_equal(big_blocks.free, blocks.free)
    np.testing.assert_allclose(big_blocks.blocks, blocks.blocks, rtol=2e-6, atol=2e-6 * np.abs(blocks.blocks).max())
    assert big_blocks.blocks.flags.c_contiguous and big_blocks.blocks.base.size == big_blocks.blocks.size  # the kept extra columns given back


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_chunked_recording_blocks_equal_the_whole_pool_ones(dtype: type) -> None:
    """chunked_scaled_blocks of the (p, bias) Jacobian, 250 poses at a time (a chunk not dividing 600), equals
    scaled_blocks of the whole Jacobian: float64 to rounding, float32 within two roundings; a zero column is refused."""
    from wrenchcal.calibrate import CalibrateSettings, nominal_augmented_jacobian, select_parameters
    from wrenchcal.jacobian import chunked_scaled_blocks, scaled_blocks

    robot = get_robot("ur5e")
    whole, _ = make_pools(robot, 600, np.random.default_rng(4))
    free = select_parameters(robot, CalibrateSettings(seed=0), "all", explain=False).free
    reference = scaled_blocks(nominal_augmented_jacobian(robot, whole.q), free)
    chunked = chunked_scaled_blocks(lambda part: nominal_augmented_jacobian(robot, part), whole.q, free, chunk=250, dtype=dtype)
    assert chunked.blocks.dtype == dtype and chunked.blocks.shape == reference.blocks.shape
    np.testing.assert_array_equal(chunked.free, reference.free)
    np.testing.assert_allclose(chunked.scale, reference.scale, rtol=1e-12)
    tolerance = 1e-12 if dtype == np.float64 else 2.5e-7
    np.testing.assert_allclose(chunked.blocks, reference.blocks, rtol=tolerance, atol=tolerance * np.abs(reference.blocks).max())
    with pytest.raises(ValueError, match="zero column"):
        chunked_scaled_blocks(lambda part: np.zeros((len(part), 6, 3)), whole.q, np.array([0, 2]), chunk=250)


def test_a_large_pools_recording_blocks_are_float32_and_chunked(monkeypatch: pytest.MonkeyPatch) -> None:
    """Above LARGE_POOL, cache.recording_scaled_blocks gives float32 blocks equal to the float64 ones, with no
    whole-pool Jacobian (every call of the Jacobian sees at most a chunk)."""
    import wrenchcal.calibrate as calibrate
    import wrenchcal.jacobian as jacobian
    from wrenchcal import cache
    from wrenchcal.calibrate import CalibrateSettings, select_parameters

    robot = get_robot("ur5e")
    whole, _ = make_pools(robot, 25_000, np.random.default_rng(5))
    free = select_parameters(robot, CalibrateSettings(seed=0), "all", explain=False).free
    cache.set_enabled(False)
    try:
        small = cache.recording_scaled_blocks(robot, whole.q, free)
        sizes: list[int] = []
        original = calibrate.nominal_augmented_jacobian
        monkeypatch.setattr(calibrate, "nominal_augmented_jacobian", lambda robot, q: sizes.append(len(q)) or original(robot, q))
        monkeypatch.setattr(jacobian, "LARGE_POOL", 20_000)
        large = cache.recording_scaled_blocks(robot, whole.q, free)
    finally:
        cache.set_enabled(None)
    assert small.blocks.dtype == np.float64 and large.blocks.dtype == np.float32
    assert sizes == [10_000, 10_000, 5_000]
    np.testing.assert_allclose(large.scale, small.scale, rtol=1e-12)
    np.testing.assert_allclose(large.blocks, small.blocks, rtol=2.5e-7, atol=2.5e-7 * np.abs(small.blocks).max())


def test_qr_updates_in_a_second_thread_give_the_inline_analysis_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each chunk's QR update overlapping the next chunk's Jacobian changes nothing: the same R, scales and blocks."""
    import wrenchcal.design as design

    robot = get_robot("medrue")
    whole, _ = make_pools(robot, 900, np.random.default_rng(2))
    monkeypatch.setattr(design, "THREADED_PASS_FROM", 10**9)
    inline_ident, inline = analyse_large_pool(robot, whole.q, chunk=100)
    monkeypatch.setattr(design, "THREADED_PASS_FROM", 0)
    monkeypatch.setattr(design, "pass_threads", lambda threads, size, threaded_from=0: 2)
    threaded_ident, threaded = analyse_large_pool(robot, whole.q, chunk=100)
    np.testing.assert_array_equal(threaded.blocks, inline.blocks)
    np.testing.assert_array_equal(threaded.scale, inline.scale)
    np.testing.assert_array_equal(threaded_ident.singular_values, inline_ident.singular_values)
    assert threaded_ident.identifiable_names == inline_ident.identifiable_names


def test_an_error_in_the_background_qr_update_is_raised_not_lost(monkeypatch: pytest.MonkeyPatch) -> None:
    import wrenchcal.design as design
    import wrenchcal.jacobian as jacobian

    robot = get_robot("medrue")
    whole, _ = make_pools(robot, 300, np.random.default_rng(2))
    monkeypatch.setattr(design, "pass_threads", lambda threads, size, threaded_from=0: 2)
    original = jacobian._TriangularFactor.add
    calls: list[int] = []

    def failing(self: _TriangularFactor, jac: np.ndarray) -> None:
        calls.append(jac.shape[0])
        if len(calls) == 4:  # the pass's second chunk (the probe took two)
            raise ValueError("LAPACK dgeqrf failed (info -4)")
        original(self, jac)

    monkeypatch.setattr(jacobian._TriangularFactor, "add", failing)
    with pytest.raises(ValueError, match="dgeqrf failed"):
        analyse_large_pool(robot, whole.q, chunk=100)


def test_inverse_kinematics_in_parts_and_threads_equals_one_call(monkeypatch: pytest.MonkeyPatch) -> None:
    """A batch solved in parts of 700 poses, on 3 threads, is the batch solved at once, bit for bit."""
    import wrenchcal.design as design

    robot = get_robot("medrue")
    rng = np.random.default_rng(7)
    config = robot.config["pools"]["whole"]
    count = 5000
    position = np.column_stack([rng.uniform(*config["x_mm"], count), rng.uniform(*config["y_mm"], count), rng.choice(config["layers_z_mm"], count)]) * 1e-3
    angles = np.deg2rad(np.column_stack([rng.uniform(*config[key], count) for key in ("alpha_deg", "beta_deg", "gamma_deg")]))
    whole = robot.inverse(position, euler_xyz(angles[:, 0], angles[:, 1], angles[:, 2]))
    monkeypatch.setattr(workspace, "POSE_PART", 700)
    monkeypatch.setattr(workspace, "THREADED_POSES_FROM", 1000)
    monkeypatch.setattr(design, "pass_threads", lambda threads, size, threaded_from=0: 3 if size > threaded_from else 1)
    q, valid = workspace._inverse(robot, position, angles)
    assert 0 < np.count_nonzero(valid) < count
    np.testing.assert_array_equal(valid, whole.valid)
    np.testing.assert_array_equal(q, whole.q)


@pytest.mark.parametrize("name", ["ur5e", "panda"])
def test_joint_box_pools_in_parts_and_threads_equal_one_call(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A serial arm's pools sampled with forward kinematics in parts of 500, on 3 threads, equal those of one call."""
    import wrenchcal.design as design

    robot = get_robot(name)
    monkeypatch.setattr(workspace, "POSE_PART", 10**9)
    whole, target = make_pools(robot, 4000, pool_generator(3))
    monkeypatch.setattr(workspace, "POSE_PART", 500)
    monkeypatch.setattr(workspace, "THREADED_POSES_FROM", 1000)
    monkeypatch.setattr(design, "pass_threads", lambda threads, size, threaded_from=0: 3 if size > threaded_from else 1)
    parts_whole, parts_target = make_pools(robot, 4000, pool_generator(3))
    for pool, other in ((parts_whole, whole), (parts_target, target)):
        for field in ("q", "position", "orientation", "layer"):
            np.testing.assert_array_equal(getattr(pool, field), getattr(other, field))


def test_frame_product_equals_numpy_einsum_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    for count in (1, 7, 8193):
        angles = rng.uniform(-3.0, 3.0, (3, count))
        rotation = euler_xyz(angles[0], angles[1], angles[2])
        for left, right in ((euler_xyz(*rng.uniform(-3, 3, 3)), euler_xyz(*rng.uniform(-3, 3, 3))), (np.eye(3), rng.normal(size=(3, 3)))):
            reference = np.einsum("ji,njk,lk->nil", left, rotation, right)
            fast = medrue._frame_product(left, rotation, right)
            assert fast.flags.c_contiguous
            np.testing.assert_array_equal(fast, reference)


def test_euler_xyz_is_the_value_of_euler_xyz_with_derivatives() -> None:
    rng = np.random.default_rng(4)
    a, b, g = rng.uniform(-4.0, 4.0, (3, 500))
    np.testing.assert_array_equal(euler_xyz(a, b, g), euler_xyz_with_derivatives(a, b, g)[0])
    np.testing.assert_array_equal(euler_xyz(0.3, -0.2, 1.1), euler_xyz_with_derivatives(0.3, -0.2, 1.1)[0])


@pytest.mark.parametrize("name", ["medrue", "ur5e", "panda"])
def test_wrench_jacobians_are_those_of_jacobians(name: str) -> None:
    robot = get_robot(name)
    whole, _ = make_pools(robot, 300, np.random.default_rng(1))
    p = robot.params.nominal + np.random.default_rng(2).normal(0.0, 1e-3, len(robot.params))
    full = robot.jacobians(whole.q, p)
    assembled, d_wrench = robot.wrench_jacobians(whole.q, p)
    np.testing.assert_array_equal(assembled, full.forward.assembled)
    np.testing.assert_array_equal(d_wrench, full.d_wrench)


@pytest.mark.parametrize("name", ["medrue", "ur5e", "panda"])
def test_nominal_augmented_jacobian_is_the_predictors(name: str) -> None:
    from wrenchcal.calibrate import augmented_predictor, nominal_augmented_jacobian

    robot = get_robot(name)
    whole, _ = make_pools(robot, 300, np.random.default_rng(3))
    x0 = np.concatenate([robot.params.nominal, np.zeros(6)])
    expected = augmented_predictor(robot, whole.q)(x0).jacobian.reshape(300, 6, -1)
    fast = nominal_augmented_jacobian(robot, whole.q)
    np.testing.assert_array_equal(fast, expected)
    assert fast.flags["C_CONTIGUOUS"]  # the same layout: sums over it (the blocks' scale) run in the same order


def test_medrue_pool_equals_the_straightforward_sampler(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ω of 3,000 through the fast inverse kinematics equals Ω through the code it replaced:
    numpy's einsum for the wrist rotation, Euler matrices with their derivatives.

    Same configurations and layers; the values agree to round-off (einsum's
    summation order differs between numpy releases, so not to the last bit)."""
    robot = get_robot("medrue")
    fast, fast_target = make_pools(robot, 3000, pool_generator(0))
    monkeypatch.setattr(medrue, "_frame_product", lambda left, rotation, right: np.einsum("ji,njk,lk->nil", left, rotation, right))
    monkeypatch.setattr(workspace, "euler_xyz", lambda a, b, g: euler_xyz_with_derivatives(a, b, g)[0])
    reference, reference_target = make_pools(robot, 3000, pool_generator(0))
    for pool, other in ((fast, reference), (fast_target, reference_target)):
        np.testing.assert_array_equal(pool.layer, other.layer)
        for field in ("q", "position", "orientation"):
            np.testing.assert_allclose(getattr(pool, field), getattr(other, field), rtol=1e-12, atol=1e-13)
        assert pool.dropped_positions == other.dropped_positions


def test_inverse_validity_is_that_of_forward() -> None:
    """The inverse kinematics checks its solutions with the flange's validity: forward(q).valid, without the wrench."""
    robot = get_robot("medrue")
    rng = np.random.default_rng(6)
    config = robot.config["pools"]["whole"]
    count = 4000
    position = np.column_stack([rng.uniform(*config["x_mm"], count), rng.uniform(*config["y_mm"], count), rng.choice(config["layers_z_mm"], count)]) * 1e-3
    angles = np.deg2rad([rng.uniform(*config[key], count) for key in ("alpha_deg", "beta_deg", "gamma_deg")])
    solution = robot.inverse(position, euler_xyz(angles[0], angles[1], angles[2]))
    reachable = solution.reachable
    assert 0 < np.count_nonzero(solution.valid) < np.count_nonzero(reachable) < count  # every branch is exercised
    expected = reachable.copy()
    expected[reachable] = robot.forward(solution.q[reachable]).valid
    np.testing.assert_array_equal(solution.valid, expected)


def test_triangular_factor_of_chunks_with_growing_zero_columns() -> None:
    """R^T R = J^T J when columns become nonzero only in later chunks, and stay zero columns of R otherwise."""
    rng = np.random.default_rng(7)
    jac = rng.normal(size=(90, 6, 8)) * np.array([1.0, 1e3, 1e-4, 0.0, 1.0, 1.0, 0.0, 2.0])
    jac[:40, :, 2] = 0.0  # zero in the first chunks only
    jac[:, :, 7] = 3.0 * jac[:, :, 0]  # an exact redundancy
    factor = _TriangularFactor(8)
    for start in range(0, 90, 25):
        factor.add(np.ascontiguousarray(jac[start : start + 25].transpose(2, 1, 0)).transpose(2, 1, 0))  # parameter-major, as the robots return it
    r = factor.factor()
    flat = jac.reshape(-1, 8)
    gram = flat.T @ flat
    np.testing.assert_allclose(r.T @ r, gram, rtol=1e-12, atol=1e-12 * np.abs(gram).max())
    np.testing.assert_array_equal(r[:, [3, 6]], 0.0)
    sigma = np.concatenate([np.linalg.svd(r, compute_uv=False), np.zeros(8 - min(r.shape))])
    np.testing.assert_allclose(sigma, np.linalg.svd(flat, compute_uv=False), rtol=1e-10, atol=1e-12 * np.abs(flat).max())


@pytest.mark.parametrize("name", ["ur5e", "panda"])
def test_forward_carries_the_joint_origins_of_the_same_evaluation(name: str) -> None:
    """The joint-box sampler reads the joint origins from forward(): equal to joint_origins(q), bit for bit."""
    robot = get_robot(name)
    q = np.random.default_rng(8).uniform(robot.joint_min, robot.joint_max, size=(500, len(robot.joints)))
    origins = robot.forward(q).joint_origins
    assert origins is not None
    np.testing.assert_array_equal(origins, robot.joint_origins(q))
    medrue_robot = get_robot("medrue")
    assert medrue_robot.forward(make_pools(medrue_robot, 10, np.random.default_rng(0))[0].q).joint_origins is None
