"""Shared fixtures: the MedRUE model and random valid configurations."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from wrenchcal.robots.medrue import MedRUE
from wrenchcal.workspace import whole_workspace_pool


@pytest.fixture(scope="session")
def medrue() -> MedRUE:
    return MedRUE()


def sample_valid_q(robot: MedRUE, count: int, seed: int) -> np.ndarray:
    """``count`` valid MedRUE configurations (N, 6), SI, from the Ω sampler."""
    config = copy.deepcopy(robot.config["pools"]["whole"])
    config["configurations"] = count
    config["orientations_per_position"] = 1
    return whole_workspace_pool(robot, config, np.random.default_rng(seed)).q


@pytest.fixture(scope="session")
def valid_q(medrue: MedRUE) -> np.ndarray:
    return sample_valid_q(medrue, 60, seed=11)


@pytest.fixture(scope="session")
def perturbed_params(medrue: MedRUE) -> np.ndarray:
    """Nominal parameters with ±2 mm / ±1° errors on every parameter (mass ±2 %)."""
    rng = np.random.default_rng(5)
    p = medrue.params.nominal.copy()
    for k, kind in enumerate(medrue.params.kinds):
        scale = {"length": 2e-3, "angle": np.deg2rad(1.0), "mass": 0.02 * p[k]}[kind]
        p[k] += rng.uniform(-scale, scale)
    return p
