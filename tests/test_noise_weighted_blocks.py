"""The task indices' noise-weighted rows (:func:`wrenchcal.jacobian.noise_weighted_blocks`)."""

from __future__ import annotations

import numpy as np
import pytest

from wrenchcal.jacobian import noise_weighted_blocks, scaled_blocks


def _pool_blocks(seed: int = 3):
    rng = np.random.default_rng(seed)
    jacobian = rng.standard_normal((40, 6, 5)) * np.array([1.0, 2.0, 0.5, 0.01, 0.03, 0.02])[None, :, None]
    return jacobian, scaled_blocks(jacobian, np.array([0, 2, 3, 4], dtype=np.intp))


def test_weighted_blocks_give_the_fisher_information() -> None:
    jacobian, blocks = _pool_blocks()
    sigma = np.array([0.5, 0.5, 0.5, 0.02, 0.02, 0.02])
    weighted = noise_weighted_blocks(blocks, sigma)
    sub = jacobian[:, :, blocks.free]
    fisher = np.einsum("nri,r,nrj->ij", sub, sigma**-2.0, sub)
    information = np.einsum("nri,nrj->ij", weighted.blocks, weighted.blocks) * np.outer(weighted.scale, weighted.scale)
    np.testing.assert_allclose(information, fisher, rtol=1e-12)
    np.testing.assert_array_equal(weighted.free, blocks.free)
    # the columns are rescaled over the pool: unit RMS block norm, as scaled_blocks gives
    np.testing.assert_allclose(np.sqrt(np.mean(np.sum(weighted.blocks**2, axis=1), axis=0)), 1.0, rtol=1e-12)


def test_a_common_noise_factor_changes_nothing_and_equal_noise_is_the_paper_rows() -> None:
    _, blocks = _pool_blocks()
    sigma = np.array([1.0, 1.0, 1.0, 0.2, 0.2, 0.2])
    np.testing.assert_allclose(noise_weighted_blocks(blocks, 7.0 * sigma).blocks, noise_weighted_blocks(blocks, sigma).blocks, rtol=1e-12)
    np.testing.assert_allclose(noise_weighted_blocks(blocks, np.full(6, 0.3)).blocks, blocks.blocks, rtol=1e-12)
    assert not np.allclose(noise_weighted_blocks(blocks, sigma).blocks, blocks.blocks)


@pytest.mark.parametrize("sigma", [np.zeros(6), np.full(5, 1.0), np.array([1.0, 1.0, 1.0, np.nan, 0.2, 0.2])])
def test_bad_noise_is_refused(sigma: np.ndarray) -> None:
    _, blocks = _pool_blocks()
    with pytest.raises(ValueError, match="sigma"):
        noise_weighted_blocks(blocks, sigma)


@pytest.mark.slow
def test_the_study_i_criterion_on_weighted_rows_is_its_cramer_rao_target_error(medrue) -> None:
    """On the noise-weighted rows the I criterion's √φ is the study's predicted (CRB) Ω_t RMS (up to DETMAX's ridge)."""
    from wrenchcal.design import select_configurations
    from wrenchcal.plan import task_weight
    from wrenchcal.simulate import NoiseModel
    from wrenchcal.study import analyse_pool, make_pools, predicted_target_error

    whole, target = make_pools(medrue, 1500, np.random.default_rng(1))
    _, blocks = analyse_pool(medrue, whole)
    noise = NoiseModel()
    weighted = noise_weighted_blocks(blocks, noise.sigma / np.sqrt(noise.samples))
    chosen = select_configurations(weighted.blocks, 30, index="I", rng=np.random.default_rng(0), target=task_weight(medrue, "I", target.q, weighted))
    predicted = predicted_target_error(medrue, whole.q[np.asarray(chosen.indices)], target.q, blocks.free, noise, weighted=False)
    assert chosen.history[-1] == pytest.approx(predicted["crb"], rel=1e-3)
