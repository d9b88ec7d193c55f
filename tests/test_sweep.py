"""`wrenchcal sweep` and the executor: the same table whatever runs it, bad grids refused, columns documented."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import assert_signal_unwinds
from wrenchcal.cli import main
from wrenchcal.errors import InputError
from wrenchcal.executor import map_tasks
from wrenchcal.sweep import SWEEP_COLUMNS, SweepGrid, plan_key

DOCS = Path(__file__).resolve().parents[1] / "docs" / "sweep.md"

#: A tiny sweep: two cells (n 20 and 24) of 2 robots on a 300-configuration pool, 10 samples per configuration.
TINY = ["sweep", "--n", "20,24", "--samples", "10", "--monte-carlo", "2", "--pool-size", "300", "--seed", "1"]


def _task(shared: int, task: tuple[int, float]) -> tuple[int, int]:
    """A task that finishes out of order (the first ones sleep longest)."""
    position, pause = task
    time.sleep(pause)
    return position, shared * position


def _fails_on_three(task: int) -> int:
    if task == 3:
        raise ArithmeticError("task 3")
    return task


def test_map_tasks_returns_results_in_task_order_with_the_shared_object() -> None:
    tasks = [(k, 0.3 if k < 2 else 0.0) for k in range(6)]
    done: list[int] = []
    expected = [(k, 10 * k) for k in range(6)]
    assert map_tasks(_task, tasks, 1, shared=10) == expected
    assert map_tasks(_task, tasks, 2, shared=10, on_done=done.append) == expected
    assert sorted(done) == list(range(6))


@pytest.mark.slow  # another process pool: a few seconds
def test_map_tasks_raises_the_first_failure_of_a_task() -> None:
    assert map_tasks(_fails_on_three, [0, 1, 2], 2) == [0, 1, 2]
    for workers in (1, 2):
        with pytest.raises(ArithmeticError, match="task 3"):
            map_tasks(_fails_on_three, list(range(6)), workers)


def _sweep(args: list[str]):
    return CliRunner().invoke(main, args)


def _refused(result, option: str) -> None:
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.strip().splitlines() if line.startswith("wrenchcal:")]  # after any progress lines
    assert len(errors) == 1 and errors[0] == result.output.strip().splitlines()[-1], result.output
    assert errors[0].startswith("wrenchcal: error: ") and option in errors[0], result.output


@pytest.mark.parametrize(
    "change, option",
    [
        (["--n", "0"], "--n"),
        (["--n", ""], "--n"),
        (["--n", ","], "--n"),
        (["--n", "20,,24"], "--n"),
        (["--n", "20,20"], "--n"),
        (["--n", "2.5"], "--n"),
        (["--index", "O9"], "--index"),
        (["--index", ""], "--index"),
        (["--noise", "-1"], "--noise"),
        (["--noise", "0"], "--noise"),
        (["--noise", "nan"], "--noise"),
        (["--samples", "0"], "--samples"),
        (["--monte-carlo", "0"], "--monte-carlo"),
        (["--workers", "0"], "--workers"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers"),
        pytest.param(["--n", "301"], "--n 301 is larger than the pool", marks=pytest.mark.slow),  # after sampling the pool
        pytest.param(["--n", "3"], "--n 3 is too small", marks=pytest.mark.slow),
    ],
)
def test_bad_grids_exit_2_with_one_line_and_write_nothing(tmp_path: Path, change: list[str], option: str) -> None:
    args = TINY + ["--out", str(tmp_path / "out")]
    for k in range(0, len(change), 2):
        if change[k] in args:
            args[args.index(change[k]) + 1] = change[k + 1]
        else:
            args += change[k : k + 2]
    _refused(_sweep(args), option)
    assert list(tmp_path.iterdir()) == []


def test_scheduler_without_dask_says_how_to_install_it(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    result = _sweep(TINY + ["--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "out")])
    _refused(result, "--scheduler")
    assert "pip install wrenchcal[dask]" in result.output
    assert list(tmp_path.iterdir()) == []


def test_index_is_checked_against_the_design_module_at_run_time(monkeypatch) -> None:
    from wrenchcal import design

    with pytest.raises(InputError, match="unknown observability index O9"):
        SweepGrid(n=(20,), indices=("O1", "O9"))
    monkeypatch.setattr(design, "DESIGN_INDEX_NAMES", (*design.DESIGN_INDEX_NAMES, "O9"))
    assert SweepGrid(n=(20,), indices=("O1", "O9")).indices == ("O1", "O9")


def test_task_index_plans_are_per_samples_and_noise_the_others_shared() -> None:
    assert plan_key(20, "O1", 10, 1.0) == plan_key(20, "O1", 100, 0.5) == (20, "O1")
    assert plan_key(20, "I", 10, 1.0) != plan_key(20, "I", 100, 1.0) != plan_key(20, "I", 100, 0.5)
    assert plan_key(20, "I_orient", 10, 1.0) == (20, "I_orient", 10, 1.0)
    assert SweepGrid(n=(20,), indices=("O1", "I", "I_orient")).indices == ("O1", "I", "I_orient")


@pytest.mark.slow  # two pools' DETMAX on I
def test_a_sweeps_index_i_plan_is_plan_index_i_with_the_cells_samples() -> None:
    from wrenchcal.plan import make_plan
    from wrenchcal.robots import get_robot
    from wrenchcal.sweep import prepare_sweep

    robot = get_robot("ur5e")
    grid = SweepGrid(n=(15,), indices=("I",), samples=(5, 200), noise=(1.0,), robots=1, pool_size=1500, seed=3)
    context = prepare_sweep(robot, grid)
    for samples in (5, 200):
        plan = make_plan(robot, 15, "I", seed=3, pool_size=1500, samples=samples)
        np.testing.assert_array_equal(context.plans[plan_key(15, "I", samples, 1.0)].q, plan.q)


def test_grid_cells_in_table_order() -> None:
    grid = SweepGrid(n=(20, 40), indices=("O1", "O2"), samples=(10,), noise=(1.0, 0.5), robots=2)
    assert grid.cells()[:3] == [(20, "O1", 10, 1.0), (20, "O1", 10, 0.5), (20, "O2", 10, 1.0)]
    assert len(grid.cells()) == 8


def test_every_column_is_documented_with_its_unit() -> None:
    text = DOCS.read_text()
    documented = re.findall(r"^\| `([a-z0-9_]+)` \| ([^|]+) \|", text, flags=re.M)
    assert [name for name, _ in documented] == list(SWEEP_COLUMNS)
    for name, unit in documented:
        if name.endswith("_mm"):
            assert unit.strip() == "mm", name
        if name.endswith("_deg"):
            assert unit.strip() == "deg", name


# -- end to end (slow: each sweep calibrates a handful of simulated robots) ---------------------
@pytest.fixture(scope="module")
def serial_sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("serial") / "sweep"
    result = _sweep(TINY + ["--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def _rows(folder: Path) -> list[dict[str, str]]:
    import csv

    with open(folder / "sweep.csv", newline="") as stream:
        return list(csv.DictReader(stream))


@pytest.mark.slow
def test_sweep_writes_the_documented_table(serial_sweep: Path) -> None:
    assert sorted(p.name for p in serial_sweep.iterdir()) == [".wrenchcal-folder.json", "sweep.csv", "sweep.png"]
    header = (serial_sweep / "sweep.csv").read_text().splitlines()[0]
    assert header.split(",") == list(SWEEP_COLUMNS)
    rows = _rows(serial_sweep)
    assert [(r["n"], r["mc_robot"]) for r in rows] == [("20", "1"), ("20", "2"), ("24", "1"), ("24", "2")]
    assert all(r["converged"] == "true" and float(r["predicted_position_rms_mm"]) > 0 for r in rows)
    # robot k is the same simulated robot in every cell: its drawing error does not depend on the cell
    for k in ("1", "2"):
        assert len({r["drawing_position_rms_mm"] for r in rows if r["mc_robot"] == k}) == 1
    assert rows[0]["drawing_position_rms_mm"] != rows[1]["drawing_position_rms_mm"]
    # calibration corrects the orientation the wrench sees
    assert all(float(r["achieved_orientation_rms_deg"]) < float(r["drawing_orientation_rms_deg"]) for r in rows)


@pytest.mark.slow
def test_sweep_csv_is_identical_for_two_workers(serial_sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    result = _sweep(TINY + ["--workers", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "sweep.csv").read_bytes() == (serial_sweep / "sweep.csv").read_bytes()


@pytest.mark.slow
def test_sweep_csv_is_identical_on_a_dask_local_cluster(serial_sweep: Path, tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    out = tmp_path / "sweep"
    result = _sweep(TINY + ["--scheduler", "local", "--workers", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "sweep.csv").read_bytes() == (serial_sweep / "sweep.csv").read_bytes()


@pytest.mark.slow
def test_robot_k_does_not_depend_on_how_many_robots(serial_sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    args = list(TINY)
    args[args.index("--monte-carlo") + 1] = "1"
    args[args.index("--n") + 1] = "24"
    result = _sweep(args + ["--out", str(out)])
    assert result.exit_code == 0, result.output
    assert _rows(out) == [r for r in _rows(serial_sweep) if r["n"] == "24" and r["mc_robot"] == "1"]


@pytest.mark.slow
def test_ctrl_c_leaves_no_folder(tmp_path: Path) -> None:
    # a shell running this suite in the background starts children with SIGINT ignored: restore the default
    child = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); from wrenchcal.cli import main; main()"
    args = [sys.executable, "-c", child, *TINY, "--monte-carlo", "4", "--workers", "2", "--out", str(tmp_path / "out")]
    process = subprocess.Popen(args, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=os.environ | {"PYTHONUNBUFFERED": "1"})
    assert process.stderr is not None
    for line in process.stderr:  # wait until the calibrations run
        if "calibrations (" in line:
            break
    time.sleep(2.0)
    assert_signal_unwinds(process, signal.SIGINT, tmp_path, timeout=120)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["medrue", "ur5e"])
def test_reproduce_quick_is_byte_identical_with_two_workers(tmp_path: Path, robot: str) -> None:
    outs = []
    for workers in ("1", "2"):
        out = tmp_path / f"workers{workers}"
        result = CliRunner().invoke(main, ["reproduce", "--quick", "--robot", robot, "--monte-carlo", "2", "--workers", workers, "--out", str(out)])
        assert result.exit_code == 0, result.output
        outs.append(out)
    names = sorted(p.name for p in outs[0].iterdir())
    assert names == sorted(p.name for p in outs[1].iterdir())
    for name in names:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
