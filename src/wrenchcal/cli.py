"""The ``wrenchcal`` command line. Only this module and :mod:`wrenchcal.io` touch files or the terminal.

Every command reports bad input as one line on stderr (``wrenchcal: error: ...``)
and exits with status 2, leaving no output file behind.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Callable, TypeVar

import click
import numpy as np

from wrenchcal import __version__
from wrenchcal.io import InputError, read_joints, read_parameters, write_table
from wrenchcal.robots import get_robot
from wrenchcal.robots.base import POSITION_COLUMNS, WRENCH_COLUMNS, Robot

F = TypeVar("F", bound=Callable[..., object])

EXIT_INPUT = 2


def fail(message: str) -> "NoReturn":  # type: ignore[name-defined]  # noqa: F821
    """Print one error line to stderr and exit with status 2."""
    click.echo(f"wrenchcal: error: {message}", err=True)
    sys.exit(EXIT_INPUT)


def reports_input_errors(command: F) -> F:
    """Turn :class:`InputError` and ``ValueError`` raised by a command into ``fail``."""

    @functools.wraps(command)
    def wrapper(*args: object, **kwargs: object) -> object:
        try:
            return command(*args, **kwargs)
        except (InputError, ValueError) as exc:
            fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)

    return wrapper  # type: ignore[return-value]


def load_robot_and_params(robot_name: str, params_path: str | None) -> tuple[Robot, np.ndarray]:
    """The robot by name and its parameters (file, or nominal when ``params_path`` is None)."""
    robot = get_robot(robot_name)
    p = robot.params.nominal.copy() if params_path is None else read_parameters(params_path, robot.params, robot.name)
    return robot, p


robot_option = click.option("--robot", "robot_name", default="medrue", show_default=True, help="Robot model.")
seed_option = click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random generator; the same seed gives the same files.")


@click.group(invoke_without_command=True, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="wrenchcal")
@click.pass_context
def main(ctx: click.Context) -> None:
    """Calibrate a robot's kinematics from the gravity wrench seen by its own force-torque sensor.

    Without a command, runs `wrenchcal reproduce` on the built-in MedRUE default.
    """
    if ctx.invoked_subcommand is None:
        ctx.invoke(reproduce)


@main.command()
@click.option("--joints", "joints_path", required=True, type=click.Path(dir_okay=False), help="CSV of joints: q1_mm, q2_deg, ..., q6_deg.")
@click.option("--params", "params_path", type=click.Path(dir_okay=False), help="Parameter JSON (default: nominal).")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="Output CSV.")
@robot_option
@reports_input_errors
def forward(joints_path: str, params_path: str | None, out_path: str, robot_name: str) -> None:
    """Evaluate the model for every row of a joint file.

    Writes the joints, the tool centre x_mm, y_mm, z_mm (world frame), the gravity
    wrench Fx_N ... Tz_Nm (sensor frame) and `valid` (true where the mechanism
    closes and the configuration is inside the workspace limits). Where a
    mechanism cannot close, the position and wrench cells are empty.
    """
    robot, p = load_robot_and_params(robot_name, params_path)
    q, as_read = read_joints(joints_path, robot.joints.columns, robot.joints.to_si)
    result = robot.forward(q, p)
    columns: dict[str, object] = {c: as_read[c] for c in robot.joints.columns}
    for k, c in enumerate(POSITION_COLUMNS):
        columns[c] = _cells(result.position[:, k] * 1e3, result.assembled)
    for k, c in enumerate(WRENCH_COLUMNS):
        columns[c] = _cells(result.wrench[:, k], result.assembled)
    columns["valid"] = result.valid
    write_table(out_path, columns)  # type: ignore[arg-type]
    click.echo(f"wrote {out_path}: {len(q)} configurations, {int(result.valid.sum())} valid", err=True)


def _cells(values: np.ndarray, defined: np.ndarray) -> list[object]:
    """Floats where defined, empty cells elsewhere."""
    return [float(v) if ok else "" for v, ok in zip(values.tolist(), defined.tolist())]


@main.command()
@click.option("--out", "out_dir", default="wrenchcal-report", show_default=True, type=click.Path(file_okay=False), help="Output folder.")
@seed_option
@click.option("--quick", is_flag=True, help="A small, fast version of the study.")
@reports_input_errors
def reproduce(out_dir: str = "wrenchcal-report", seed: int = 0, quick: bool = False) -> None:
    """Run the paper's simulation study and write the report to --out."""
    from wrenchcal.report.study_report import run_reproduce

    run_reproduce(Path(out_dir), seed=seed, quick=quick)
