"""Ordering of calibration plans, and the select / identifiability / plan commands."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import main
from wrenchcal.io import read_table
from wrenchcal.plan import move_times, order_configurations, path_length


def test_points_on_a_line_are_visited_in_order() -> None:
    rng = np.random.default_rng(0)
    x = rng.permutation(np.linspace(0.0, 1.0, 30))
    q = np.column_stack([x, np.zeros((30, 5))])
    order = order_configurations(q, np.ones(6))
    visited = x[order]
    assert np.all(np.diff(visited) > 0) or np.all(np.diff(visited) < 0)


def test_order_is_a_permutation_and_no_longer_than_nearest_neighbour() -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, (60, 6))
    speeds = np.array([0.05, 0.5, 0.5, 0.5, 0.5, 1.0])
    order = order_configurations(q, speeds, max_passes=100)
    assert sorted(order.tolist()) == list(range(60))
    times = move_times(q, speeds)
    nn_only = order_configurations(q, speeds, max_passes=0)
    assert path_length(order, times) <= path_length(nn_only, times) + 1e-12
    assert path_length(order, times) < path_length(np.arange(60), times)
    # the move time is the slowest joint's
    assert times[0, 1] == pytest.approx(np.max(np.abs(q[0] - q[1]) / speeds))


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    return CliRunner()


def test_identifiability_command(runner, tmp_path) -> None:
    result = runner.invoke(main, ["identifiability", "--pool-size", "800", "--json", str(tmp_path / "id.json")])
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "id.json").read_text())
    assert data["rank"] == 27 and len(data["identifiable"]) == 27 and len(data["eliminated"]) == 22
    x0 = next(e for e in data["eliminated"] if e["name"] == "x0")
    assert x0["reason"] == "no effect" and x0["condition_after"] is None
    assert x0["why"].startswith("a translation")
    why = {e["name"]: e["why"] for e in data["eliminated"]}
    assert why["alpha0"].startswith("a rotation about the vertical") and why["xS"].startswith("the lever arm")


def test_identifiability_command_for_a_serial_arm(runner, tmp_path) -> None:
    result = runner.invoke(main, ["identifiability", "--robot", "ur5e", "--pool-size", "600", "--json", str(tmp_path / "id.json")])
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "id.json").read_text())
    why = {e["name"]: e["why"] for e in data["eliminated"]}
    assert data["rank"] == 18  # 24 with the six sensor biases (calibrate's augmented model)
    assert all(why[f"d{x}{j}"].startswith("a translation") for x in "da" for j in range(1, 7))
    assert why["dtheta1"].startswith("a rotation about the vertical")
    # joints 2-4 are parallel: two of their three offsets go, each with a partner about the same axis
    parallel = [n for n in ("dtheta2", "dtheta3", "dtheta4") if n in why]
    assert len(parallel) == 2 and all("same axis" in why[n] for n in parallel)


def test_select_command_writes_distinct_configurations(runner, tmp_path) -> None:
    out, js = tmp_path / "sel.csv", tmp_path / "sel.json"
    result = runner.invoke(main, ["select", "--index", "O1", "--n", "12", "--pool-size", "600", "--out", str(out), "--json", str(js), "--pool-out", str(tmp_path / "pool.csv")])
    assert result.exit_code == 0, result.output
    numbers, _, comments = read_table(out, ["pool_row", "q1_mm", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg"])
    assert len(set(numbers["pool_row"].tolist())) == 12
    assert any(c.startswith("index: O1 =") for c in comments)
    data = json.loads(js.read_text())
    assert np.all(np.diff(data["history"]) >= -1e-15)
    assert set(data["final_indices"]) == {"O1", "O2", "O3", "O4", "O5"}
    assert data["final_indices"]["O1"] == pytest.approx(data["history"][-1])
    # choosing again from the written pool gives the same rows
    again = runner.invoke(main, ["select", "--n", "12", "--pool", str(tmp_path / "pool.csv"), "--out", str(tmp_path / "sel2.csv")])
    assert again.exit_code == 0, again.output
    numbers2, _, _ = read_table(tmp_path / "sel2.csv", ["pool_row", "q1_mm", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg"])
    np.testing.assert_array_equal(numbers2["pool_row"], numbers["pool_row"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--n", "700", "--pool-size", "600"], "larger than the pool"),
        (["--n", "3", "--pool-size", "600"], "too small"),
    ],
)
def test_select_bad_arguments(runner, tmp_path, args, message) -> None:
    out = tmp_path / "sel.csv"
    result = runner.invoke(main, ["select", "--out", str(out)] + args)
    assert result.exit_code == 2 and message in result.output
    assert not out.exists()


def test_select_unknown_index_is_a_usage_error(runner, tmp_path) -> None:
    result = runner.invoke(main, ["select", "--index", "O7", "--out", str(tmp_path / "s.csv")])
    assert result.exit_code == 2 and "O7" in result.output


def test_plan_command_orders_a_selection(runner, tmp_path) -> None:
    out = tmp_path / "plan.csv"
    result = runner.invoke(main, ["plan", "--n", "15", "--pool-size", "600", "--out", str(out)])
    assert result.exit_code == 0, result.output
    numbers, texts, comments = read_table(out, ["config_id", "q1_mm", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg"], text_columns=["config_id"])
    assert texts["config_id"] == [f"c{k:03d}" for k in range(1, 16)]
    assert comments[0] == "robot: medrue" and comments[1].startswith("index: O1 =")
    ordered, unordered = (float(v) for v in comments[2].split("total move time ")[1].replace(" s (unordered", "").replace(" s)", "").split())
    assert ordered <= unordered
