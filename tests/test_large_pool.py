"""The bounded-memory analysis of large pools (jacobian.analyse_large_pool) equals analyse_pool."""

from __future__ import annotations

import numpy as np
import pytest

from wrenchcal.design import select_configurations
from wrenchcal.jacobian import analyse_large_pool, analyse_pool
from wrenchcal.robots import get_robot
from wrenchcal.workspace import make_pools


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
