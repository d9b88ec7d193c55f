"""Shared fixtures: the MedRUE model and random valid configurations; a cache folder of the test run's own."""

from __future__ import annotations

import copy
import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from wrenchcal.robots.medrue import MedRUE
from wrenchcal.workspace import whole_workspace_pool

_TEST_CACHE: str | None = None


def pytest_configure(config: pytest.Config) -> None:
    """Point WRENCHCAL_CACHE at a fresh folder of this process (each xdist worker has its own), before any test
    module is imported: the tests, and the commands they start, never read or write the user's cache."""
    global _TEST_CACHE
    _TEST_CACHE = tempfile.mkdtemp(prefix="wrenchcal-test-cache-")
    os.environ["WRENCHCAL_CACHE"] = _TEST_CACHE
    os.environ.pop("WRENCHCAL_NO_CACHE", None)


def pytest_unconfigure(config: pytest.Config) -> None:
    if _TEST_CACHE is not None:
        shutil.rmtree(_TEST_CACHE, ignore_errors=True)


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


def assert_signal_unwinds(process: subprocess.Popen, number: int, folder: Path, timeout: float) -> str:
    """Send ``number`` (SIGINT or SIGTERM) to a running wrenchcal; within ``timeout`` s it exits 130 or 143 with one line, leaving ``folder`` empty.

    Returns its stderr.
    """
    process.send_signal(number)
    _, stderr = process.communicate(timeout=timeout)
    code, line = (130, "wrenchcal: interrupted") if number == signal.SIGINT else (143, "wrenchcal: terminated")
    assert process.returncode == code, stderr
    assert stderr.strip().splitlines()[-1] == line
    assert "Traceback" not in stderr
    assert list(folder.iterdir()) == []
    return stderr
