"""plan --index I / I_orient [--target] and the orientation index I_orient (issue 11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import main

POOL = ["--pool-size", "400", "--no-cache"]


def run(args: list[str]):
    return CliRunner().invoke(main, args)


def one_error_line(result) -> str:
    lines = [line for line in result.output.splitlines() if line.startswith("wrenchcal: error:")]
    assert result.exit_code == 2, result.output
    assert len(lines) == 1, result.output
    return lines[0]


def ridge_prior(blocks: np.ndarray) -> np.ndarray:
    """Index I's default prior precision: ridge * diag(M_pool) / N (DetmaxSettings.ridge = 1e-6)."""
    return 1e-6 * np.einsum("nij,nij->j", blocks, blocks) / blocks.shape[0]


def phi_of(blocks: np.ndarray, rows, weight: np.ndarray, prior: np.ndarray) -> float:
    stacked = blocks[np.asarray(rows)].reshape(-1, blocks.shape[2])
    return float(np.trace(np.linalg.solve(stacked.T @ stacked + np.diag(prior), weight)))


@pytest.mark.slow
def test_plan_index_i_lowers_the_predicted_target_variance_below_o1() -> None:
    """make_plan(index="I") on the plan's own (p, bias) blocks: its value is sqrt(phi) of its criterion, and its predicted error below O1's."""
    from wrenchcal.cache import recording_scaled_blocks
    from wrenchcal.plan import make_plan, plan_pool, task_weight
    from wrenchcal.robots import get_robot
    from wrenchcal.task_criterion import posterior_rms

    robot = get_robot("medrue")
    task = make_plan(robot, 12, "I", 0, pool_size=300)
    o1 = make_plan(robot, 12, "O1", 0, pool_size=300)
    pool_q, target_q = plan_pool(robot, 300, 0), plan_pool(robot, 300, 0, target=True)
    scaled = recording_scaled_blocks(robot, pool_q, task.free)
    weight = task_weight(robot, "I", target_q, scaled)
    bias = task.free >= len(robot.params)
    assert np.any(bias) and np.all(weight[bias] == 0.0) and np.all(weight[:, bias] == 0.0)  # the bias does not move the TCP
    criterion = task.criterion
    assert criterion is not None and criterion.samples == 50
    assert task.value == pytest.approx(np.sqrt(criterion.phi(task.selection.indices)), rel=1e-9)
    predicted = posterior_rms(robot, "I", target_q, pool_q[task.selection.indices], augmented=True)
    assert task.predicted_rms == pytest.approx(predicted, rel=1e-9)
    assert task.as_dict()["prediction"]["predicted_rms_mm"] == task.predicted_rms
    assert predicted < posterior_rms(robot, "I", target_q, pool_q[o1.selection.indices], augmented=True)
    assert o1.criterion is None and "prediction" not in o1.as_dict()


@pytest.mark.slow  # a plan on I with a target file and a holdout: about 4 s (plan --index I's round trip stays in test_plan_task_index*)
def test_plan_index_i_with_a_target_file_and_holdout(tmp_path: Path) -> None:
    from wrenchcal.plan import plan_pool
    from wrenchcal.robots import get_robot

    robot = get_robot("medrue")
    q = plan_pool(robot, 400, 3, target=True)[:2] / robot.joints.to_si  # valid configurations, file units
    target = tmp_path / "target.csv"
    target.write_text(",".join(robot.joints.columns) + "\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in q))
    out = tmp_path / "plan.csv"
    result = run(["plan", "--index", "I", "--target", str(target), "--n", "20", "--holdout", "3", "--out", str(out), *POOL])
    assert result.exit_code == 0, result.output
    assert "index I over 2 target configurations" in result.output
    lines = out.read_text().splitlines()
    assert lines[1].startswith("# index: I = ") and sum(not line.startswith("#") for line in lines) == 21
    assert (tmp_path / "plan_holdout.csv").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--index", "O1", "--target", "TARGET"], "--index I only"),
        (["--index", "I", "--fit", "payload"], "use it with --fit all"),
        (["--index", "I_orient"], "serial arms"),
        (["--index", "I", "--target", "BAD"], "invalid at nominal"),
    ],
)
def test_plan_task_index_errors_exit_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    (tmp_path / "target.csv").write_text("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n0,0,0,0,0,0\n")
    (tmp_path / "bad.csv").write_text("q1_mm,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n0,170,170,170,170,0\n")
    args = [{"TARGET": str(tmp_path / "target.csv"), "BAD": str(tmp_path / "bad.csv")}.get(a, a) for a in args]
    result = run(["plan", "--n", "20", "--out", str(tmp_path / "plan.csv"), *args, *POOL])
    assert message in one_error_line(result)
    assert not (tmp_path / "plan.csv").exists()


def test_select_index_i_orient_on_ur5e_and_refused_on_medrue(tmp_path: Path) -> None:
    out = tmp_path / "out.csv"
    result = run(["select", "--robot", "ur5e", "--index", "I_orient", "--n", "20", "--out", str(out), *POOL])
    assert result.exit_code == 0, result.output
    assert out.read_text().splitlines()[1].startswith("# index: I_orient = ")
    result = run(["select", "--robot", "medrue", "--index", "I_orient", "--n", "20", "--out", str(tmp_path / "m.csv"), *POOL])
    assert "--index I_orient is for serial arms" in one_error_line(result)
    assert not (tmp_path / "m.csv").exists()


@pytest.fixture(scope="module")
def ur5e_orientation():
    """UR5e pool blocks (300 configurations), its Ω_t and the I_orient weight on them."""
    from wrenchcal.jacobian import analyse_pool, orientation_task_weight
    from wrenchcal.robots import get_robot
    from wrenchcal.workspace import make_pools, pool_generator

    robot = get_robot("ur5e")
    whole, target = make_pools(robot, 300, pool_generator(0))
    _, blocks = analyse_pool(robot, whole)
    return robot, target.q[:50], blocks, orientation_task_weight(robot, target.q[:50], blocks, chunk=16)


def test_orientation_weight_is_the_mean_of_the_scaled_angular_jacobian_products(ur5e_orientation) -> None:
    from wrenchcal.arm_study import tool_angular_jacobian

    robot, target_q, blocks, weight = ur5e_orientation
    omega = tool_angular_jacobian(robot, target_q, robot.params.nominal)[:, :, blocks.free] / blocks.scale
    want = sum(w.T @ w for w in omega) / len(omega)
    np.testing.assert_allclose(weight, want, rtol=1e-12, atol=1e-15 * np.abs(want).max())
    assert np.linalg.eigvalsh(weight)[-1] > 0.0


def test_i_orient_woodbury_updates_equal_recomputation(ur5e_orientation) -> None:
    from wrenchcal import design
    from wrenchcal.design import DetmaxSettings, select_configurations

    _, _, blocks, weight = ur5e_orientation
    arr = blocks.blocks
    prior = ridge_prior(arr)
    engine = design._TaskOptimal(design._Pool(arr, 64), DetmaxSettings(refresh_every=10**6), weight, prior)
    rng = np.random.default_rng(23)
    size = arr.shape[0]
    current = list(rng.choice(size, size=20, replace=False))
    engine.load(np.array(current))
    for _ in range(40):
        if rng.uniform() < 0.5 and len(current) > 12:
            engine.update(current.pop(int(rng.integers(len(current)))), -1.0)
        else:
            new = int(rng.choice(np.setdiff1d(np.arange(size), current)))
            current.append(new)
            engine.update(new, 1.0)
    cov, info = engine.cov.copy(), engine.info.copy()
    engine.load(np.array(current))
    np.testing.assert_allclose(info, engine.info, rtol=1e-12, atol=1e-12 * np.abs(engine.info).max())
    np.testing.assert_allclose(cov, engine.cov, rtol=1e-8, atol=1e-10 * np.abs(engine.cov).max())
    result = select_configurations(arr, 20, "I_orient", target=weight)
    assert result.index == "I_orient"
    assert result.value == pytest.approx(np.sqrt(phi_of(arr, result.indices, weight, prior)), rel=1e-9)
    assert np.all(np.diff(result.history) <= 1e-15)
