"""The ``wrenchcal`` command line. Only this module and :mod:`wrenchcal.io` touch files or the terminal.

Every command reports bad input as one line on stderr (``wrenchcal: error: ...``)
and exits with status 2, leaving no output file behind.
"""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path
from typing import Callable, TypeVar

import click
import numpy as np

from wrenchcal import __version__
from wrenchcal.io import InputError, read_joints, read_parameters, write_json, write_table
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


pool_size_option = click.option(
    "--pool-size", type=click.IntRange(min=1), default=None, help="Configurations in the whole-workspace pool Ω (default: the robot's workspace data, 40,000 for the MedRUE)."
)


class _Progress:
    """Progress lines on stderr, at most one per ``interval`` seconds per label."""

    def __init__(self, interval: float = 2.0) -> None:
        self.interval = interval
        self.last: dict[str, float] = {}

    def __call__(self, label: str, done: int, total: int, note: str = "") -> None:
        now = time.perf_counter()
        if done == total or now - self.last.get(label, -1e9) >= self.interval:
            self.last[label] = now
            count = f"{done}/{total}" if total else f"iteration {done}"
            click.echo(f"    {label}: {count} {note}".rstrip(), err=True)


def _pool_and_identifiability(robot: Robot, pool_size: int | None, seed: int, pool_path: str | None, progress: _Progress):
    """Ω (sampled, or read from ``pool_path``) with its identifiability analysis and scaled blocks."""
    from wrenchcal.study import analyse_pool, make_pools
    from wrenchcal.workspace import ConfigurationPool

    if pool_path is None:
        click.echo(f"sampling the pool Ω (seed {seed})", err=True)
        whole, _ = make_pools(robot, pool_size, np.random.default_rng(seed), lambda d, t: progress("pool", d, t))
    else:
        q, _ = read_joints(pool_path, robot.joints.columns, robot.joints.to_si, optional=POOL_EXTRA_COLUMNS)
        result = robot.forward(q)
        if not np.all(result.valid):
            bad = np.flatnonzero(~result.valid)
            raise InputError(f"{pool_path}: {bad.size} configuration(s) invalid at nominal parameters (first: data row {bad[0] + 1})")
        whole = ConfigurationPool("whole", q, result.position, np.zeros((len(q), 3)), np.zeros(len(q), dtype=int), 0)
    click.echo(f"identification Jacobian and identifiability over {len(whole)} configurations", err=True)
    ident, blocks = analyse_pool(robot, whole, lambda d, t: progress("jacobian", d, t))
    return whole, ident, blocks


#: Columns of a pool file besides the joints (written by `select --pool-out` and `reproduce`).
POOL_EXTRA_COLUMNS = ("x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg", "layer", "pool_row")


def _identifiability_document(robot: Robot, ident, n_configs: int) -> dict:
    return {
        "robot": robot.name,
        "configurations": n_configs,
        "parameters": len(robot.params),
        "rank": ident.rank,
        "identifiable": list(ident.identifiable_names),
        "eliminated": [
            {"name": e.name, "reason": e.reason, "condition_after": e.condition_after if np.isfinite(e.condition_after) else None} for e in ident.eliminated
        ],
        "condition_before": ident.condition_before if np.isfinite(ident.condition_before) else None,
        "condition_after": ident.condition_after if np.isfinite(ident.condition_after) else None,
        "singular_values": [float(v) for v in ident.singular_values],
    }


@main.command()
@robot_option
@pool_size_option
@seed_option
@click.option("--pool", "pool_path", type=click.Path(dir_okay=False), help="Use the configurations of this joint CSV as Ω instead of sampling.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the analysis as JSON.")
@reports_input_errors
def identifiability(robot_name: str, pool_size: int | None, seed: int, pool_path: str | None, json_path: str | None) -> None:
    """Which parameters the gravity wrench can identify (paper §4.1).

    On the column-scaled wrench Jacobian of the pool at nominal parameters: zero
    columns are removed ("no effect"), then the column whose removal most lowers
    the condition number at unchanged rank ("redundant"), until the columns
    equal the rank.
    """
    robot = get_robot(robot_name)
    whole, ident, _ = _pool_and_identifiability(robot, pool_size, seed, pool_path, _Progress())
    document = _identifiability_document(robot, ident, len(whole))
    click.echo(f"{ident.rank} of {len(robot.params)} parameters identifiable; condition number of the scaled Jacobian {ident.condition_after:.4g}")
    click.echo("identifiable: " + " ".join(ident.identifiable_names))
    for e in ident.eliminated:
        click.echo(f"eliminated: {e.name:8s} {e.reason}")
    if json_path is not None:
        write_json(json_path, document)


@main.command()
@click.option("--index", "index_name", default="O1", show_default=True, type=click.Choice(["O1", "O2", "O3", "O4", "O5"]), help="Observability index to maximise.")
@click.option("--n", "n_configs", default=100, show_default=True, type=int, help="Calibration configurations to choose.")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="CSV of the chosen configurations (pool_row and joints).")
@click.option("--pool-out", "pool_out", type=click.Path(dir_okay=False), help="Also write the pool Ω as CSV.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the index history, identifiable set and final O1–O5 as JSON.")
@click.option("--pool", "pool_path", type=click.Path(dir_okay=False), help="Choose from the configurations of this joint CSV instead of sampling Ω.")
@robot_option
@pool_size_option
@seed_option
@reports_input_errors
def select(
    index_name: str, n_configs: int, out_path: str, pool_out: str | None, json_path: str | None, pool_path: str | None, robot_name: str, pool_size: int | None, seed: int
) -> None:
    """Choose calibration configurations by DETMAX on an observability index (paper §4.1)."""
    from wrenchcal.design import select_configurations

    robot = get_robot(robot_name)
    progress = _Progress()
    whole, ident, blocks = _pool_and_identifiability(robot, pool_size, seed, pool_path, progress)
    if n_configs > len(whole):
        raise InputError(f"--n {n_configs} is larger than the pool ({len(whole)} configurations)")
    needed = -(-ident.rank // 6)
    if n_configs < needed:
        raise InputError(f"--n {n_configs} is too small: {ident.rank} identifiable parameters need at least {needed} configurations (6 wrench rows each)")
    click.echo(f"DETMAX on {index_name}: {n_configs} of {len(whole)} configurations, {ident.rank} identifiable parameters", err=True)
    result = select_configurations(
        blocks.blocks, n_configs, index=index_name, rng=np.random.default_rng(seed), progress=lambda it, v: progress(f"DETMAX {index_name}", it, 0, f"{index_name} = {v:.6g}")
    )
    to_file = robot.joints.to_si
    chosen = np.asarray(result.indices)
    value = result.value
    columns = {"pool_row": chosen.tolist()} | {c: whole.q[chosen, k] / to_file[k] for k, c in enumerate(robot.joints.columns)}
    write_table(out_path, columns, comments=[f"robot: {robot.name}", f"index: {index_name} = {value!r} (DETMAX, {n_configs} of {len(whole)})"])
    if pool_out is not None:
        pool_columns = {c: whole.q[:, k] / to_file[k] for k, c in enumerate(robot.joints.columns)}
        pool_columns |= {c: whole.position[:, k] * 1e3 for k, c in enumerate(POSITION_COLUMNS)}
        write_table(pool_out, pool_columns, comments=[f"robot: {robot.name}", f"pool: {len(whole)} configurations, seed {seed}"])
    if json_path is not None:
        write_json(
            json_path,
            {
                "robot": robot.name,
                "index": index_name,
                "n": n_configs,
                "pool_size": len(whole),
                "seed": seed,
                "chosen_pool_rows": chosen.tolist(),
                "history": [float(v) for v in result.history],
                "final_indices": result.observability.as_dict(),
                "iterations": int(result.iterations),
                "stop_reason": result.stop_reason,
                "identifiability": _identifiability_document(robot, ident, len(whole)),
            },
        )
    click.echo(f"{index_name} = {value:.6g} after {result.iterations} DETMAX iterations (start {result.start_value:.6g}); wrote {out_path}", err=True)


@main.command()
@click.option("--out", "out_dir", default="wrenchcal-report", show_default=True, type=click.Path(file_okay=False), help="Output folder.")
@seed_option
@click.option("--quick", is_flag=True, help="A small, fast version of the study.")
@reports_input_errors
def reproduce(out_dir: str = "wrenchcal-report", seed: int = 0, quick: bool = False) -> None:
    """Run the paper's simulation study and write the report to --out."""
    from wrenchcal.report.study_report import run_reproduce

    run_reproduce(Path(out_dir), seed=seed, quick=quick)
