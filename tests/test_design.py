"""Tests of wrenchcal.design: DETMAX selection of calibration configurations."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from wrenchcal import design
from wrenchcal.design import (
    START_RANDOM,
    STOP_MAX_EXCURSION,
    STOP_MAX_ITERATIONS,
    DetmaxSettings,
    select_configurations,
)
from wrenchcal.observability import INDEX_NAMES, indices_of_jacobian

SPECTRAL = ("O2", "O3", "O4", "O5")


def toy_blocks(size: int, rows: int, params: int, seed: int) -> np.ndarray:
    """Correlated candidate blocks: a smooth random map of two angles, plus candidate-size spread."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-np.pi, np.pi, size=(size, 2))
    freq = rng.integers(-2, 3, size=(2 * params, 2))
    features = np.cos(angles @ freq.T + rng.uniform(0, 2 * np.pi, size=2 * params))
    mixing = rng.standard_normal((2 * params, rows * params))
    blocks = (features @ mixing).reshape(size, rows, params)
    blocks += 0.3 * rng.standard_normal(blocks.shape)
    return blocks / np.sqrt(np.einsum("nij,nij->j", blocks, blocks) / size)


def logdet_of(blocks: np.ndarray, design_rows) -> float:
    stacked = blocks[list(design_rows)].reshape(-1, blocks.shape[2])
    return float(np.linalg.slogdet(stacked.T @ stacked)[1])


def index_of(blocks: np.ndarray, design_rows, index: str) -> float:
    stacked = blocks[list(design_rows)].reshape(-1, blocks.shape[2])
    return getattr(indices_of_jacobian(stacked, len(design_rows)), index)


def test_packed_logdet_matches_slogdet_and_flags_indefinite_matrices() -> None:
    rng = np.random.default_rng(0)
    packed = design._Packed(4)
    x = rng.standard_normal((50, 4, 6))
    mats = x @ x.transpose(0, 2, 1) + 0.1 * np.eye(4)
    mats[7] -= 5.0 * np.eye(4)  # indefinite
    got = packed.logdet(mats[:, packed.rows, packed.cols].T)
    want = np.linalg.slogdet(mats)[1]
    assert got[7] == -np.inf
    np.testing.assert_allclose(np.delete(got, 7), np.delete(want, 7), rtol=1e-12)
    gram = packed.gram(x.transpose(2, 1, 0))
    np.testing.assert_allclose(gram, (x @ x.transpose(0, 2, 1))[:, packed.rows, packed.cols].T, rtol=1e-12)


def whitener_of(info: np.ndarray) -> np.ndarray:
    return np.linalg.inv(np.linalg.cholesky(info))


def engine_on_random_design(blocks: np.ndarray, chunk_size: int, screen_batch: int, rng: np.random.Generator, count: int) -> tuple[design._DOptimal, list[int]]:
    """An O1 engine on ``blocks`` loaded with ``count`` distinct candidates drawn with ``rng``, and that design."""
    engine = design._DOptimal(design._Pool(blocks, chunk_size=chunk_size), DetmaxSettings(screen_batch=screen_batch))
    current = list(rng.choice(blocks.shape[0], size=count, replace=False))
    engine.load(np.array(current))
    return engine, current


def exact_gains(engine: design._DOptimal, whitener: np.ndarray) -> np.ndarray:
    """The exact gain of every candidate at ``M^-1 = whitener^T whitener``, from fresh bounds (the engine's keys untouched)."""
    return design._GainBounds(engine.pool, engine.packed, engine.settings).exact(np.arange(engine.pool.size), whitener)


def test_determinant_lemma_gains_equal_log_det_differences() -> None:
    blocks = toy_blocks(80, 3, 7, seed=1)
    engine = design._DOptimal(design._Pool(blocks, chunk_size=32), DetmaxSettings())
    chosen = np.arange(0, 80, 8)
    engine.load(chosen)
    packed = engine.packed
    base = logdet_of(blocks, chosen)
    add = engine.bounds.exact(np.arange(80), whitener_of(engine.info))
    want_add = [logdet_of(blocks, list(chosen) + [i]) - base for i in range(80)]
    np.testing.assert_allclose(add, want_add, rtol=1e-10, atol=1e-10)
    forms = design._whitened_forms(packed, blocks, chosen, whitener_of(engine.info))
    remove = packed.logdet(packed.identity_plus(forms, -1.0))
    want_remove = [logdet_of(blocks, np.delete(chosen, k)) - base for k in range(chosen.shape[0])]
    np.testing.assert_allclose(remove, want_remove, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_gain_bounds_stay_upper_bounds_through_additions_and_removals(dtype) -> None:
    """Every stored bound, from exact gains, float32 Hadamard passes or float32 log-det passes,
    bounds the exact gain at every later design (the level accounts for the removals)."""
    rng = np.random.default_rng(3)
    engine, current = engine_on_random_design(toy_blocks(300, 6, 9, seed=2).astype(dtype), 64, 4, rng, 12)
    bounds = engine.bounds
    for step in range(40):
        whitener = whitener_of(engine.info)
        if step % 5 == 1:
            bounds.full_pass(whitener)
        elif step % 5 == 3:
            bounds.logdet_pass(whitener, np.zeros(300, dtype=bool))
        elif step % 5 == 4:
            bounds.tighten(rng.choice(300, size=50, replace=False), whitener)
        exact = exact_gains(engine, whitener)
        assert np.all(exact <= np.exp(bounds.key - bounds.level)), step
        if rng.uniform() < 0.5 and len(current) > 6:
            out = current.pop(int(rng.integers(len(current))))
            engine.update(out, -1.0)
        else:
            new = int(rng.choice(np.setdiff1d(np.arange(300), current)))
            current.append(new)
            engine.update(new, 1.0)
    np.testing.assert_allclose(engine.info, engine.pool.information(np.array(current)), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("scale", [1e-6, 1e-2, 1.0, 30.0, 1e4])
def test_float32_hadamard_bounds_are_upper_bounds_and_tight(scale: float) -> None:
    """The float32 Hadamard bound of every block is >= sum_a log(1 + (Q_i)_aa) computed in float64, and within
    its margins of it, from gains of 1e-11 to 1e9 (a zero block: 0 <= bound <= 1e-29)."""
    rng = np.random.default_rng(int(round(np.log10(scale))) + 10)
    rows, params, count = 6, 9, 3000
    blocks = (rng.standard_normal((count, rows, params)) * rng.lognormal(0.0, 1.0, (count, 1, 1))).astype(np.float32)
    blocks[7] = 0.0
    info = np.cov(rng.standard_normal((params, 400))) * 100.0
    whitener = np.linalg.inv(np.linalg.cholesky(info)) * scale
    flat = blocks.reshape(-1, params).astype(np.float64)
    norms = (np.sqrt(np.einsum("ij,ij->i", flat, flat)) * (1.0 + 1e-6)).astype(np.float32).reshape(count, rows)
    bound = design._float32_hadamard_bounds(blocks.reshape(-1, params), norms, whitener, rows)
    diagonal = np.einsum("ij,ij->i", flat @ whitener.T, flat @ whitener.T).reshape(count, rows)
    exact = np.log1p(diagonal).sum(axis=1)
    assert np.all(bound >= exact)
    assert np.all(bound <= exact * (1.0 + 1e-3) + 1e-5)
    assert 0.0 < bound[7] <= 1e-29


@pytest.mark.parametrize("condition", [1e8, 1e12, 1e14])
def test_float32_hadamard_bounds_stay_upper_bounds_where_the_float32_product_cancels(condition: float) -> None:
    """Rows close to the stiffest direction of an ill-conditioned M: the float32 products lose most of their digits,
    and the bound must still be >= the float64 value (it fails without the product's error term)."""
    rng = np.random.default_rng(int(np.log10(condition)))
    rows, params, count = 6, 9, 3000
    basis, _ = np.linalg.qr(rng.standard_normal((params, params)))
    info = basis @ np.diag(np.logspace(0.0, np.log10(condition), params)) @ basis.T
    whitener = np.linalg.inv(np.linalg.cholesky(info))
    blocks = (rng.standard_normal((count, rows, params)) * 1e-4 + rng.standard_normal((count, rows, 1)) * basis[:, -1]).astype(np.float32)
    flat = blocks.reshape(-1, params).astype(np.float64)
    norms = (np.sqrt(np.einsum("ij,ij->i", flat, flat)) * (1.0 + 1e-6)).astype(np.float32).reshape(count, rows)
    bound = design._float32_hadamard_bounds(blocks.reshape(-1, params), norms, whitener, rows)
    white = flat @ whitener.T
    exact = np.log1p(np.einsum("ij,ij->i", white, white).reshape(count, rows)).sum(axis=1)
    assert np.all(np.isfinite(bound)) and np.all(bound >= exact)


def excursion(engine: design._DOptimal, current: list[int], signs: tuple[float, ...], rng: np.random.Generator) -> None:
    """Moves on ``engine`` and ``current``: +1 adds the screened best addition, -1 removes a random design point."""
    for sign in signs:
        if sign > 0:
            chosen = engine.best_addition(np.isin(np.arange(engine.pool.size), current))
            assert chosen is not None
            current.append(chosen)
        else:
            chosen = int(current[int(rng.integers(len(current)))])
            current.remove(chosen)
        engine.update(chosen, sign)


@pytest.mark.parametrize("seed", range(3))
def test_an_accepted_excursion_raises_the_level_and_every_bound_still_holds(seed: int) -> None:
    """commit(): keys set before the excursion are valid at the raised level lambda_min(M_start^-1 M_end);
    keys set during it keep their bound; no bound falls below an exact gain."""
    rng = np.random.default_rng(seed)
    engine, current = engine_on_random_design(toy_blocks(300, 6, 9, seed=20 + seed), 64, 4, rng, 14)
    bounds = engine.bounds
    raised = 0
    for _ in range(12):
        saved = engine.snapshot()
        excursion(engine, current, (1.0, -1.0, 1.0, -1.0), rng)  # an exchange of two points, with screened additions
        during = {int(i) for where, _ in bounds.saved for i in np.arange(300)[where]}
        before = (bounds.key - bounds.level).copy()
        level = bounds.level
        engine.commit(saved)
        raised += bounds.level > level
        after = bounds.key - bounds.level
        moved = np.array(sorted(during), dtype=int)
        np.testing.assert_allclose(after[moved], before[moved], rtol=0, atol=1e-12)  # a key set during it: the same bound
        assert np.all(after <= before + 1e-12)  # never looser
        exact = exact_gains(engine, whitener_of(engine.info))
        assert np.all(exact <= np.exp(after))
    assert raised > 0


@pytest.mark.parametrize("seed", range(4))
def test_an_excursion_that_grows_m_in_every_direction_leaves_the_bounds_valid(seed: int) -> None:
    """r >= m: two additions and one removal can leave M_end > M_start in every direction (c > 1);
    the level must not rise above the excursion's start then (helper-29's counter-example)."""
    rng = np.random.default_rng(seed)
    engine, current = engine_on_random_design(toy_blocks(200, 6, 4, seed=40 + seed), 64, 1, rng, 3)
    bounds = engine.bounds
    grew = 0
    for _ in range(10):
        saved = engine.snapshot()
        start_info = engine.info.copy()
        excursion(engine, current, (1.0, 1.0, -1.0), rng)
        white = np.linalg.inv(np.linalg.cholesky(start_info))
        grew += np.linalg.eigvalsh(white @ engine.info @ white.T)[0] > 1.0
        engine.commit(saved)
        assert bounds.level <= saved.level + 1e-12
        exact = exact_gains(engine, whitener_of(engine.info))
        assert np.all(exact <= np.exp(bounds.key - bounds.level) * (1 + 1e-9))
    assert grew > 0  # the case is exercised


def test_each_o1_addition_is_the_brute_force_argmax() -> None:
    rng = np.random.default_rng(14)
    engine, current = engine_on_random_design(toy_blocks(2000, 6, 10, seed=13), 512, 2, rng, 15)
    for _ in range(12):
        excluded = np.zeros(2000, dtype=bool)
        excluded[current] = True
        exact = exact_gains(engine, whitener_of(engine.info))
        exact[excluded] = -np.inf
        chosen = engine.best_addition(excluded)
        assert chosen == int(np.argmax(exact))
        current.append(chosen)
        engine.update(chosen, 1.0)
        out = engine.best_removal(np.array(current))
        current.remove(out)
        engine.update(out, -1.0)


def test_restore_undoes_an_excursion_exactly() -> None:
    blocks = toy_blocks(100, 6, 8, seed=4)
    engine = design._DOptimal(design._Pool(blocks, chunk_size=40), DetmaxSettings())
    engine.load(np.arange(10))
    keys, info, level = engine.bounds.key.copy(), engine.info.copy(), engine.bounds.level
    saved = engine.snapshot()
    engine.update(50, 1.0)
    engine.bounds.full_pass(whitener_of(engine.info))
    engine.update(3, -1.0)
    engine.best_addition(np.isin(np.arange(100), [0, 1, 2, 4, 5, 6, 7, 8, 9, 50]))
    engine.restore(saved)
    np.testing.assert_array_equal(engine.bounds.key, keys)
    np.testing.assert_array_equal(engine.info, info)
    assert engine.bounds.level == level


def test_float32_blocks_are_used_as_their_values() -> None:
    blocks = toy_blocks(600, 6, 9, seed=15).astype(np.float32)
    for index in ("O1", "O3"):
        single = select_configurations(blocks, 10, index)
        double = select_configurations(blocks.astype(np.float64), 10, index)
        assert single.indices.tolist() == double.indices.tolist()
        assert single.value == pytest.approx(double.value, rel=1e-12)


@pytest.mark.parametrize("index", SPECTRAL)
@pytest.mark.parametrize("subspace", [1, 3, 20])
def test_eigenvalue_bounds_are_upper_bounds(index: str, subspace: int) -> None:
    blocks = toy_blocks(300, 6, 11, seed=5)
    pool = design._Pool(blocks, chunk_size=300)
    engine = design._Spectral(pool, DetmaxSettings(screen_subspace=subspace), index)
    for seed in range(3):
        chosen = np.random.default_rng(seed).choice(300, size=6, replace=False)
        engine.load(chosen)
        lam, vec, basis_t = engine._basis()
        proj = blocks @ basis_t.T
        diag = np.einsum("nik,nik->kn", proj, proj)
        for sign, rows in ((1.0, np.arange(300)), (-1.0, chosen)):
            bound = design._spectral_bounds(index, lam, diag[:, rows], 6, sign)
            refined = engine._refined(rows, sign, lam, vec)
            exact = engine.exact(rows, sign)
            assert np.all(exact <= refined * (1 + 1e-10) + 1e-14), (index, sign)
            assert np.all(refined <= bound * (1 + 1e-10) + 1e-14), (index, sign)


@pytest.mark.parametrize("index", SPECTRAL)
def test_screening_returns_the_brute_force_choice(index: str) -> None:
    blocks = toy_blocks(400, 6, 10, seed=6)
    pool = design._Pool(blocks, chunk_size=150)
    engine = design._Spectral(pool, DetmaxSettings(screen_batch=2), index)
    rng = np.random.default_rng(7)
    for _ in range(6):
        chosen = np.sort(rng.choice(400, size=int(rng.integers(3, 9)), replace=False))  # removals stay regular
        engine.load(chosen)
        excluded = np.zeros(400, dtype=bool)
        excluded[chosen] = True
        values = engine.exact(np.arange(400), 1.0)
        values[excluded] = -np.inf
        assert engine.best_addition(excluded) == int(np.argmax(values))
        assert engine.best_removal(chosen) == int(chosen[np.argmax(engine.exact(chosen, -1.0))])


def test_screening_evaluates_few_candidates_exactly() -> None:
    blocks = toy_blocks(3000, 6, 12, seed=8)
    result = select_configurations(blocks, 10, "O3", settings=DetmaxSettings(max_iterations=0))
    engine = design._Spectral(design._Pool(blocks, 3000), DetmaxSettings(), "O3")
    engine.load(result.indices)
    excluded = np.zeros(3000, dtype=bool)
    excluded[result.indices] = True
    engine.best_addition(excluded)
    assert engine.evaluations < 300  # of 2990 candidates


def test_lazy_greedy_start_equals_plain_greedy() -> None:
    blocks = toy_blocks(250, 6, 9, seed=9)
    opts = DetmaxSettings(ridge=1e-6, screen_batch=1)
    lazy, evaluations, _ = design._greedy_start(design._Pool(blocks, 64), 12, opts)
    ridge = opts.ridge * np.sum(blocks**2, axis=(0, 1)) / 250
    info, plain = np.diag(ridge), []
    for _ in range(12):
        gains = [
            -np.inf if i in plain else np.linalg.slogdet(info + blocks[i].T @ blocks[i])[1] for i in range(250)
        ]
        plain.append(int(np.argmax(gains)))
        info += blocks[plain[-1]].T @ blocks[plain[-1]]
    assert lazy.tolist() == plain
    assert evaluations < 12 * 250


def test_a_large_pools_greedy_start_takes_its_first_steps_over_the_sample_then_over_the_pool(monkeypatch: pytest.MonkeyPatch) -> None:
    """Above GREEDY_SAMPLE_FROM: the first k > 1 steps (the ridge-dominated ones) are plain greedy over every
    stride-th candidate, the rest plain greedy over the whole pool (MedRUE blocks: a ridge phase of several steps)."""
    from wrenchcal.jacobian import analyse_pool
    from wrenchcal.robots import get_robot
    from wrenchcal.workspace import make_pools

    monkeypatch.setattr(design, "GREEDY_SAMPLE_FROM", 1000)
    monkeypatch.setattr(design, "GREEDY_SAMPLE", 750)
    size, n, stride = 3000, 20, 4
    robot = get_robot("medrue")
    whole, _ = make_pools(robot, size, np.random.default_rng(3))
    blocks = analyse_pool(robot, whole)[1].blocks
    opts = DetmaxSettings()
    order, _, _ = design._greedy_start(design._Pool(blocks, 512), n, opts)
    info = np.diag(opts.ridge * np.sum(blocks**2, axis=(0, 1)) / size)
    over_sample, over_pool = [], []
    for step in range(n):
        gains = np.linalg.slogdet(info + np.einsum("nri,nrj->nij", blocks, blocks))[1]
        gains[order[:step]] = -np.inf
        over_pool.append(int(np.argmax(gains)) == order[step])
        over_sample.append(int(np.argmax(gains[::stride])) * stride == order[step])
        info += blocks[order[step]].T @ blocks[order[step]]
    sampled = over_sample.index(False)  # the sample's phase: its first steps
    assert sampled > 1 and all(over_pool[sampled:])
    assert not all(over_pool[:sampled])  # the sample's choice differs from the pool's at some step: the phase is real
    assert np.unique(order).shape == (n,)
    for flush_fraction in (0.9, 1.0):  # the phase does not follow the speed setting (1.0: no pass would run by itself)
        assert design._greedy_start(design._Pool(blocks, 512), n, replace(opts, flush_fraction=flush_fraction))[0].tolist() == order.tolist()
    monkeypatch.setattr(design, "GREEDY_SAMPLE_FROM", size)  # not above it: plain greedy over the pool throughout
    plain, _, _ = design._greedy_start(design._Pool(blocks, 512), n, opts)
    assert plain.tolist() != order.tolist() and plain[0] != order[0]


@pytest.mark.parametrize("index", INDEX_NAMES)
@pytest.mark.parametrize("start", ["greedy", "random"])
def test_history_never_decreases_and_the_design_has_n_distinct_points(index: str, start: str) -> None:
    blocks = toy_blocks(300, 6, 10, seed=10)
    result = select_configurations(
        blocks, 8, index, rng=np.random.default_rng(11), settings=DetmaxSettings(start=start)
    )
    assert result.indices.shape == (8,)
    assert np.unique(result.indices).shape == (8,)
    assert np.all(np.diff(result.indices) > 0)
    assert np.all(np.diff(result.history) >= 0.0)
    assert result.history.shape == (result.iterations + 1,)
    assert result.excursion_lengths.shape == result.accepted.shape == (result.iterations,)
    assert result.value >= result.start_value
    assert np.all(result.history[1:][result.accepted] > result.history[:-1][result.accepted])
    assert result.stop_reason == STOP_MAX_EXCURSION
    assert np.all(np.abs(result.excursion_lengths[-2:]) == DetmaxSettings().max_excursion)
    assert index_of(blocks, result.start_indices, index) == pytest.approx(result.start_value, rel=1e-9)


@pytest.mark.parametrize("index", INDEX_NAMES)
def test_final_indices_are_those_of_the_chosen_blocks(index: str) -> None:
    blocks = toy_blocks(200, 6, 7, seed=12)
    result = select_configurations(blocks, 6, index)
    stacked = blocks[result.indices].reshape(-1, 7)
    sigma = np.linalg.svd(stacked, compute_uv=False)
    assert result.observability.O1 == pytest.approx(np.prod(sigma) ** (1 / 7) / np.sqrt(6), rel=1e-10)
    assert result.observability.O2 == pytest.approx(sigma[-1] / sigma[0], rel=1e-10)
    assert result.observability.O5 == pytest.approx(1 / np.sum(1 / sigma), rel=1e-10)
    assert result.value == pytest.approx(getattr(result.observability, index), rel=1e-9)


def tiny_pool(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((12, 2, 4)) * rng.uniform(0.2, 1.5, size=(12, 1, 1))


@pytest.mark.parametrize("seed", range(8))
def test_o1_finds_the_brute_force_optimum_of_tiny_pools_from_a_random_start(seed: int) -> None:
    blocks = tiny_pool(seed)
    best = max(itertools.combinations(range(12), 4), key=lambda rows: logdet_of(blocks, rows))
    result = select_configurations(
        blocks, 4, "O1", rng=np.random.default_rng(seed), settings=DetmaxSettings(start=START_RANDOM)
    )
    assert tuple(result.indices) == best


@pytest.mark.parametrize("seed", range(8))
def test_o5_finds_the_brute_force_optimum_of_tiny_pools(seed: int) -> None:
    blocks = tiny_pool(seed)
    best = max(itertools.combinations(range(12), 4), key=lambda rows: index_of(blocks, rows, "O5"))
    assert tuple(select_configurations(blocks, 4, "O5").indices) == best


def planted_pool() -> np.ndarray:
    """Three blocks stacking to 2 Q (every sigma = 2, O2 = 1) at rows 20, 41, 42 among 57 weak ones."""
    rng = np.random.default_rng(13)
    rotation, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    planted = 2.0 * rotation.T.reshape(3, 2, 6)
    poor = 0.3 * rng.standard_normal((57, 2, 6))
    return np.concatenate([poor[:20], planted[:1], poor[20:40], planted[1:], poor[40:]])


@pytest.mark.parametrize("index", INDEX_NAMES)
def test_finds_a_planted_optimal_design_among_poor_candidates(index: str) -> None:
    result = select_configurations(planted_pool(), 3, index)
    assert result.indices.tolist() == [20, 41, 42]
    assert result.observability.O2 == pytest.approx(1.0)


@pytest.mark.parametrize("index", ["O1", "O5"])
@pytest.mark.parametrize("seed", range(4))
def test_smooth_indices_reach_the_planted_design_from_random_starts(index: str, seed: int) -> None:
    """O1 and O5 are smooth; O2-O4 can stall from a random start (see docs/design_selection.md)."""
    result = select_configurations(
        planted_pool(), 3, index, rng=np.random.default_rng(seed), settings=DetmaxSettings(start=START_RANDOM)
    )
    assert result.indices.tolist() == [20, 41, 42]
    assert result.start_indices.tolist() != [20, 41, 42]


@pytest.mark.parametrize("index", INDEX_NAMES)
def test_longer_excursions_never_end_below_plain_exchange(index: str) -> None:
    blocks = toy_blocks(400, 6, 10, seed=15)
    exchange = select_configurations(blocks, 8, index, settings=DetmaxSettings(max_excursion=1))
    detmax = select_configurations(blocks, 8, index, settings=DetmaxSettings(max_excursion=3))
    assert detmax.value >= exchange.value
    assert detmax.start_value == exchange.start_value


def test_choice_does_not_depend_on_chunking_refresh_or_a_fixed_column_scaling_for_o1() -> None:
    blocks = toy_blocks(500, 6, 9, seed=16)
    reference = select_configurations(blocks, 10, "O1")
    rechunked = select_configurations(blocks, 10, "O1", settings=DetmaxSettings(chunk_size=37, refresh_every=1))
    rescaled = select_configurations(blocks * np.logspace(-2, 2, 9), 10, "O1")
    assert rechunked.indices.tolist() == reference.indices.tolist()
    assert rescaled.indices.tolist() == reference.indices.tolist()
    np.testing.assert_allclose(rechunked.history, reference.history, rtol=1e-12)


def test_random_start_is_reproducible_from_the_generator_and_greedy_needs_none() -> None:
    blocks = toy_blocks(300, 6, 8, seed=17)
    opts = DetmaxSettings(start=START_RANDOM)
    one = select_configurations(blocks, 7, "O1", rng=np.random.default_rng(5), settings=opts)
    two = select_configurations(blocks, 7, "O1", rng=np.random.default_rng(5), settings=opts)
    assert one.start_indices.tolist() == two.start_indices.tolist()
    assert one.indices.tolist() == two.indices.tolist()
    greedy = select_configurations(blocks, 7, "O1")
    assert greedy.indices.tolist() == select_configurations(blocks, 7, "O1", rng=np.random.default_rng(1)).indices.tolist()


def test_progress_reports_every_iteration_with_the_history() -> None:
    blocks = toy_blocks(200, 6, 8, seed=18)
    calls: list[tuple[int, float]] = []
    result = select_configurations(blocks, 6, "O1", progress=lambda it, value: calls.append((it, value)))
    assert [it for it, _ in calls] == list(range(result.iterations + 1))
    np.testing.assert_array_equal([value for _, value in calls], result.history)


def test_max_iterations_stops_the_search() -> None:
    blocks = toy_blocks(200, 6, 8, seed=19)
    result = select_configurations(blocks, 6, "O3", settings=DetmaxSettings(max_iterations=3))
    assert result.iterations == 3
    assert result.stop_reason == STOP_MAX_ITERATIONS
    none = select_configurations(blocks, 6, "O3", settings=DetmaxSettings(max_iterations=0))
    assert none.indices.tolist() == none.start_indices.tolist()


def test_choosing_the_whole_pool_returns_it() -> None:
    blocks = toy_blocks(5, 6, 8, seed=20)
    result = select_configurations(blocks, 5, "O1")
    assert result.indices.tolist() == [0, 1, 2, 3, 4]
    assert result.value == result.start_value


def test_a_rank_deficient_pool_is_rejected() -> None:
    blocks = toy_blocks(50, 6, 5, seed=21)
    blocks[:, :, 4] = blocks[:, :, 3]
    with pytest.raises(ValueError, match="singular information matrix"):
        select_configurations(blocks, 5, "O1")
    blocks[:, :, 2] = 0.0
    with pytest.raises(ValueError, match=r"all-zero parameter columns \[2\]"):
        select_configurations(blocks, 5, "O1")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"blocks": np.ones((10, 6))}, r"shape \(N, r, m\); got ndim=2"),
        ({"blocks": np.full((4, 6, 3), np.nan)}, "finite"),
        ({"blocks": np.ones((0, 6, 3))}, "N, r, m >= 1"),
        ({"n": 11}, r"n must be in \[1, N=10\]"),
        ({"n": 0}, r"n must be in \[1, N=10\]"),
        ({"n": 2.0}, "n must be an integer"),
        ({"n": 1}, "n=1 configurations give n\\*r=6 wrench rows for m=9 parameters; at least 2"),
        ({"index": "O6"}, "index must be one of"),
        ({"settings": DetmaxSettings(start=START_RANDOM)}, "rng must be a numpy.random.Generator"),
        ({"settings": DetmaxSettings(start=START_RANDOM), "rng": 3}, "got int"),
    ],
)
def test_bad_arguments_raise_clear_value_errors(kwargs: dict, match: str) -> None:
    call = {"blocks": toy_blocks(10, 6, 9, seed=22), "n": 3, "index": "O1"} | kwargs
    with pytest.raises(ValueError, match=match):
        select_configurations(call.pop("blocks"), call.pop("n"), call.pop("index"), **call)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("start", "best"),
        ("ridge", 0.0),
        ("max_excursion", 0),
        ("max_iterations", -1),
        ("min_improvement", -1e-3),
        ("refresh_every", 0),
        ("chunk_size", 1.5),
        ("screen_batch", 0),
        ("screen_growth", 1),
        ("screen_subspace", 0),
        ("singular_rtol", 1.0),
        ("threads", 0),
        ("threads", True),
    ],
)
def test_bad_settings_are_rejected(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        DetmaxSettings(**{field: value})


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_o1_passes_on_threads_choose_the_same_design_bit_for_bit(dtype) -> None:
    """Threads share a pass by chunks; every chunk is computed as on one thread."""
    blocks = toy_blocks(6000, 6, 12, seed=4).astype(dtype)
    settings = DetmaxSettings(chunk_size=512)  # 12 pass chunks: each thread gets several
    one = select_configurations(blocks, 30, "O1", settings=replace(settings, threads=1))
    three = select_configurations(blocks, 30, "O1", settings=replace(settings, threads=3))
    np.testing.assert_array_equal(three.indices, one.indices)
    np.testing.assert_array_equal(three.history, one.history)
    assert three.value == one.value and three.exact_evaluations == one.exact_evaluations


def test_pass_threads_default_to_one_below_the_large_pool_size() -> None:
    assert design.pass_threads(None, design.THREADED_PASS_FROM) == 1
    assert 1 <= design.pass_threads(None, design.THREADED_PASS_FROM + 1) <= design.MAX_PASS_THREADS
    assert design.pass_threads(3, 10) == 3


# ------------------------------------------------------------------ index I (task-oriented)


def task_weight(params: int, seed: int) -> np.ndarray:
    """A PSD weight of rank 3 (one 'position' Jacobian of 3 rows), as the mean of P^T P over targets."""
    rng = np.random.default_rng(seed)
    p = rng.standard_normal((4, 3, params))
    return np.mean(p.transpose(0, 2, 1) @ p, axis=0)


def phi_of(blocks: np.ndarray, rows, weight: np.ndarray, prior: np.ndarray) -> float:
    stacked = blocks[list(rows)].reshape(-1, blocks.shape[2])
    return float(np.trace(np.linalg.solve(stacked.T @ stacked + np.diag(prior), weight)))


def test_task_woodbury_updates_equal_recomputation() -> None:
    blocks = toy_blocks(200, 6, 9, seed=21)
    weight, prior = task_weight(9, 22), np.full(9, 1e-3)
    engine = design._TaskOptimal(design._Pool(blocks, 64), DetmaxSettings(refresh_every=10**6), weight, prior)
    rng = np.random.default_rng(23)
    current = list(rng.choice(200, size=12, replace=False))
    engine.load(np.array(current))
    for _ in range(40):
        if rng.uniform() < 0.5 and len(current) > 4:
            out = current.pop(int(rng.integers(len(current))))
            engine.update(out, -1.0)
        else:
            new = int(rng.choice(np.setdiff1d(np.arange(200), current)))
            current.append(new)
            engine.update(new, 1.0)
    cov, info = engine.cov.copy(), engine.info.copy()
    engine.load(np.array(current))
    np.testing.assert_allclose(info, engine.info, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cov, engine.cov, rtol=1e-9, atol=1e-12 * np.abs(engine.cov).max())


def test_task_changes_equal_the_recomputed_criterion() -> None:
    blocks = toy_blocks(60, 6, 7, seed=24)
    weight, prior = task_weight(7, 25), np.full(7, 1e-3)
    engine = design._TaskOptimal(design._Pool(blocks, 64), DetmaxSettings(), weight, prior)
    chosen = np.arange(0, 60, 6)
    engine.load(chosen)
    base = phi_of(blocks, chosen, weight, prior)
    gains = engine._change(np.arange(60), 1.0)
    want = [base - phi_of(blocks, list(chosen) + [i], weight, prior) for i in range(60)]
    np.testing.assert_allclose(gains, want, rtol=1e-9, atol=1e-12)
    losses = engine._change(chosen, -1.0)
    want = [phi_of(blocks, np.delete(chosen, k), weight, prior) - base for k in range(chosen.shape[0])]
    np.testing.assert_allclose(losses, want, rtol=1e-8, atol=1e-12)


def test_task_change_bounds_hold_for_every_subspace_cut() -> None:
    """The screening bound of each addition's change (leading directions in float32, capped at 1 each,
    the tail in closed form) is >= the exact change for every candidate, whatever the cut, with float32
    blocks too, and never above tr(T_i) (up to rounding) with every direction kept; heavily weighted rows
    (large Q_i: a design that barely informs the parameters yet) make it much tighter than tr(T_i)."""
    for chosen in (np.arange(0, 500, 25), np.array([0, 250])):
        for dtype in (np.float64, np.float32):
            blocks = toy_blocks(500, 6, 12, seed=26).astype(dtype)
            weight, prior = task_weight(12, 27), np.full(12, 1e-3)
            engine = design._TaskOptimal(design._Pool(blocks, 128), DetmaxSettings(), weight, prior)
            engine.load(chosen)
            exact = engine._change(np.arange(500), 1.0)
            _, root, _, _, _ = engine._factors()
            tasked = np.einsum("nij,jk->nik", np.asarray(blocks, dtype=float), root)
            trace = np.sum(tasked * tasked, axis=(1, 2))
            for previous in (1e-6 * exact.max(), 0.1 * exact.max(), exact.max(), 1e3 * exact.max(), 0.0):
                engine._previous_best = previous
                upper = engine._change_bounds()
                assert np.all(upper >= exact * (1.0 - 1e-12))
            assert np.all(upper <= trace * (1.0 + 1e-3) + 1e-300)  # every direction kept (previous 0): up to float32 rounding
            if chosen.shape[0] == 2:
                assert np.median(upper / trace) < 0.5


def test_task_best_addition_is_the_brute_force_argmax() -> None:
    blocks = toy_blocks(3000, 6, 10, seed=28)
    weight, prior = task_weight(10, 29), np.full(10, 1e-3)
    engine = design._TaskOptimal(design._Pool(blocks, 512), DetmaxSettings(), weight, prior)
    chosen = np.arange(0, 3000, 150)
    engine.load(chosen)
    excluded = np.zeros(3000, dtype=bool)
    excluded[chosen] = True
    for _ in range(5):  # later calls cut the bound's subspace by the previous best change
        best = engine.best_addition(excluded)
        changes = engine._change(np.arange(3000), 1.0)
        changes[excluded] = -np.inf
        assert best == int(np.argmax(changes))
        excluded[best] = True
        engine.update(best, 1.0)


def test_index_i_finds_the_brute_force_optimum_of_most_tiny_pools() -> None:
    """DETMAX is a local search: on 6 tiny pools it reaches the optimum of all 4-subsets of 12 in 5
    (the sixth ends 4 % above it); the value it reports is phi of its design, and never rises."""
    reached = 0
    for seed in range(6):
        blocks = toy_blocks(12, 2, 4, seed=30 + seed)
        weight = task_weight(4, 40 + seed)
        prior = np.full(4, 1e-6)
        result = select_configurations(blocks, 4, "I", target=weight, prior=prior)
        best = min(
            phi_of(blocks, rows, weight, prior)
            for rows in itertools.combinations(range(12), 4)
            if np.linalg.matrix_rank(blocks[list(rows)].reshape(-1, 4)) == 4
        )
        assert result.value**2 == pytest.approx(phi_of(blocks, result.indices, weight, prior), rel=1e-9)
        assert np.all(np.diff(result.history) <= 1e-15)
        assert result.value**2 >= best * (1 - 1e-9)
        reached += result.value**2 <= best * (1 + 1e-9)
    assert reached >= 5


def test_index_i_needs_a_valid_target() -> None:
    blocks = toy_blocks(50, 6, 5, seed=50)
    with pytest.raises(ValueError, match="needs target"):
        select_configurations(blocks, 5, "I")
    with pytest.raises(ValueError, match="target must be"):
        select_configurations(blocks, 5, "I", target=np.eye(4))
    with pytest.raises(ValueError, match="prior must be"):
        select_configurations(blocks, 5, "I", target=np.eye(5), prior=-np.ones(5))


@pytest.mark.parametrize("index", ["O1", "O3", "I"])
def test_a_restored_engine_makes_the_same_first_moves(index: str) -> None:
    """DETMAX reuses an excursion's first addition and removal for the longer excursions tried from the
    same design: after a rejected excursion the engine's state is restored, so both moves are the same."""
    blocks = toy_blocks(400, 6, 9, seed=41)
    settings = DetmaxSettings()
    pool = design._Pool(blocks, 64)
    chosen = np.arange(0, 400, 20)
    if index == "O1":
        engine = design._DOptimal(pool, settings)
    elif index == "I":
        engine = design._TaskOptimal(pool, settings, task_weight(9, 42), np.full(9, 1e-3))
    else:
        engine = design._Spectral(pool, settings, index)
    engine.load(chosen)
    excluded = np.zeros(400, dtype=bool)
    excluded[chosen] = True
    first_addition, first_removal = engine.best_addition(excluded), engine.best_removal(chosen)
    for _ in range(3):  # excursions of growing length, each rejected
        saved = engine.snapshot()
        current = list(chosen)
        for _ in range(2):
            added = engine.best_addition(excluded)
            excluded[added] = True
            current.append(added)
            engine.update(added, 1.0)
        for _ in range(2):
            removed = engine.best_removal(np.array(current))
            current.remove(removed)
            engine.update(removed, -1.0)
        engine.restore(saved)
        excluded[:] = False
        excluded[chosen] = True
        assert engine.best_addition(excluded) == first_addition
        assert engine.best_removal(chosen) == first_removal


@pytest.mark.parametrize("index", ["O1", "O3", "I"])
def test_a_kept_greedy_order_as_start_gives_the_same_selection(index: str) -> None:
    """greedy_order is the greedy start; passed back as start_indices, DETMAX ends where it ends from scratch
    (O1 without the greedy's gain bounds: a fresh pass gives others, and the same exact choices)."""
    blocks = toy_blocks(600, 6, 9, seed=61)
    task = {"target": task_weight(9, 62)} if index == "I" else {}
    fresh = select_configurations(blocks, 20, index, **task)
    order = design.greedy_order(blocks, 20)
    assert order.shape == (20,) and np.unique(order).size == 20
    np.testing.assert_array_equal(np.sort(order), fresh.start_indices)
    kept = select_configurations(blocks, 20, index, start_indices=order, **task)
    np.testing.assert_array_equal(kept.indices, fresh.indices)
    np.testing.assert_array_equal(kept.history, fresh.history)


@pytest.mark.parametrize(
    ("start", "match"),
    [
        (np.arange(4), "must be 5 integers"),
        (np.arange(5.0), "must be 5 integers"),
        (np.array([0, 1, 2, 3, 3]), "distinct rows"),
        (np.array([0, 1, 2, 3, 40]), r"distinct rows in \[0, 40\)"),
        (np.array([-1, 1, 2, 3, 4]), "distinct rows"),
    ],
)
def test_bad_start_indices_raise_clear_value_errors(start: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        select_configurations(toy_blocks(40, 6, 9, seed=63), 5, "O1", start_indices=start)


def test_an_addition_is_found_when_the_screened_gains_are_not_positive() -> None:
    """Contenders evaluated after a first batch whose best gain is -inf (an indefinite form) or 0: no log of 0."""
    blocks = np.zeros((4, 2, 2))
    blocks[0] = blocks[1] = [[1e10, 0.0], [1e10, 0.0]]
    blocks[2] = blocks[3] = [[1e-9, 0.0], [0.0, 0.0]]
    bounds = design._GainBounds(design._Pool(blocks, 64), design._Packed(2), DetmaxSettings(screen_batch=2, flush_fraction=1.0))
    bounds.key[:] = [10.0, 10.0, 5.0, 5.0]
    assert bounds.best_addition(np.eye(2), np.zeros(4, dtype=bool)) in (2, 3)


def test_a_shorter_greedy_order_is_the_start_of_a_longer_one() -> None:
    """Each greedy step is the argmax given the earlier ones, whatever n: what lets one kept order serve every n."""
    blocks = toy_blocks(500, 6, 9, seed=71)
    longest = design.greedy_order(blocks, 40)
    for n in (2, 7, 25, 40):
        np.testing.assert_array_equal(design.greedy_order(blocks, n), longest[:n])


def test_task_change_bounds_hold_on_badly_scaled_columns() -> None:
    """Index I's float32 bound pass divides the columns by their RMS: parameters in units eight decades
    apart (and a prior that keeps some barely informed) still give bounds >= every exact change."""
    rng = np.random.default_rng(81)
    blocks = toy_blocks(400, 6, 10, seed=80) * np.logspace(-4, 4, 10)
    weight = task_weight(10, 82) * np.outer(np.logspace(-4, 4, 10), np.logspace(-4, 4, 10)) ** -1
    prior = np.logspace(-4, 4, 10) ** -2 * 1e-2
    engine = design._TaskOptimal(design._Pool(blocks, 64), DetmaxSettings(), weight, prior)
    for chosen in (np.arange(0, 400, 20), rng.choice(400, 40, replace=False), np.array([3, 150])):
        engine.load(chosen)
        exact = engine._change(np.arange(400), 1.0)
        for previous in (0.0, 0.05 * exact.max(), exact.max()):
            engine._previous_best = previous
            assert np.all(engine._change_bounds() >= exact * (1.0 - 1e-12))
