"""The ``wrenchcal`` command line. Only this module and :mod:`wrenchcal.io` touch files or the terminal.

Every command reports bad input as one line on stderr (``wrenchcal: error: ...``)
and exits with status 2, leaving no output file behind; ``calibrate`` exits with
status 3 when the data cannot calibrate the robot (rank-deficient, no convergence).

The mapping of errors to exit statuses lives in one place, :class:`WrenchcalGroup`
(see :mod:`wrenchcal.errors`): :class:`~wrenchcal.errors.WrenchcalError` gives its
``exit_code``, click's usage errors and OS errors give 2, Ctrl-C gives 130, SIGTERM 143; every
message is one line. Any other exception is a bug and is not caught. Every
command runs in an :func:`~wrenchcal.io.output_transaction` (no new file unless it
succeeds) and, before it starts, :func:`check_command_paths` refuses outputs that
collide with an input or with each other.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import re
import signal
import sys
import threading
import time
from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterator, Literal, Mapping, NoReturn, Sequence, TypedDict, TypeVar, Unpack

import click
import numpy as np

from wrenchcal import __version__
from wrenchcal.errors import EXIT_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED, InputError, Terminated, VerdictError, WrenchcalError, format_items, one_line
from wrenchcal.io import (
    after_commit,
    atomic_write,
    check_paths,
    is_special_file,
    output_transaction,
    read_joint_table,
    read_joints,
    read_parameters,
    read_sensor_bias,
    read_start_bias,
    report_written,
    staged_folder,
    write_json,
    write_table,
)
from wrenchcal.robots import BUILTIN_ROBOTS, get_robot
from wrenchcal.robots.base import POSITION_COLUMNS, QUATERNION_COLUMNS, WRENCH_COLUMNS, GravityRobot, Robot
from wrenchcal.rotations import quaternion_from_rotation

F = TypeVar("F", bound=Callable[..., object])

def fail(message: str) -> NoReturn:
    """Stop the command with one error line and exit status 2 (raises :class:`InputError`)."""
    raise InputError(message)


def reports_input_errors(command: F) -> F:
    """Kept for older commands: errors are now mapped to exit statuses by :class:`WrenchcalGroup` alone."""
    return command


# -- paths: every command's inputs and outputs, checked before it runs -------------
class OutputFile(click.Path):
    """A file option the command writes; ``side_files(path)`` names the files written beside it."""

    wrenchcal_role = "output"

    def __init__(self, side_files: Callable[[str], Mapping[str, Path]] | None = None, **kwargs: Any) -> None:
        super().__init__(dir_okay=False, **kwargs)
        self.side_files = side_files


class InputFile(click.Path):
    """A file option the command reads."""

    wrenchcal_role = "input"


#: Options whose click.Path is an output when not typed OutputFile/InputFile: --out, --json, --*-out.
_OUTPUT_OPTION = re.compile(r"^--(out|json)$|-out$")


def command_paths(command: click.Command, params: Mapping[str, object]) -> tuple[list[tuple[str, str]], list[tuple[str, str]], list[tuple[str, str]]]:
    """The inputs, output files (side files included) and output folders of one invocation, by option.

    A ``click.Path`` option is an output if typed :class:`OutputFile`, or named
    ``--out``, ``--json`` or ``--…-out``; an output folder if it is an output that
    takes no file (``file_okay=False``); otherwise an input. A plain text option
    whose value names an existing file (a robot file) counts as an input.
    """
    inputs: list[tuple[str, str]] = []
    outputs: list[tuple[str, str]] = []
    folders: list[tuple[str, str]] = []
    for param in command.params:
        if not isinstance(param, click.Option) or param.name is None:
            continue
        value = params.get(param.name)
        if not isinstance(value, (str, os.PathLike)) or not os.fspath(value):
            continue
        value = os.fspath(value)
        label = max(param.opts, key=len)
        kind = param.type
        if isinstance(kind, click.Path):
            role = getattr(kind, "wrenchcal_role", None) or ("output" if any(_OUTPUT_OPTION.search(o) for o in param.opts) else "input")
            if role == "input":
                inputs.append((label, value))
            elif not kind.file_okay:
                folders.append((label, value))
            else:
                outputs.append((label, value))
                side_files = getattr(kind, "side_files", None)
                if side_files is not None:
                    sides = [os.fspath(side) for side in side_files(value).values()]
                    if is_special_file(value):
                        names = ", ".join(os.path.basename(side) for side in sides)
                        raise InputError(f"{label} {value}: is a device or pipe; name a regular file, which can have the files written beside it ({names})")
                    outputs.extend((f"{label}'s side file", side) for side in sides)
        elif os.path.isfile(value):
            from wrenchcal.robots.robotfile import referenced_files  # lazy: keeps the CLI's import light

            inputs.append((label, value))
            inputs.extend((f"{label}'s URDF", os.fspath(urdf)) for urdf in referenced_files(value) if urdf.is_file())
    return inputs, outputs, folders


def check_command_paths(command: click.Command, params: Mapping[str, object]) -> None:
    """Refuse, before any work, outputs that are inputs or each other, folders, or unwritable (:func:`wrenchcal.io.check_paths`)."""
    inputs, outputs, folders = command_paths(command, params)
    check_paths(inputs, outputs, folders, command=command.name)


class WrenchcalCommand(click.Command):
    """A command whose paths are checked (:func:`check_command_paths`) before its callback runs."""

    def invoke(self, ctx: click.Context) -> Any:
        check_command_paths(self, ctx.params)
        return super().invoke(ctx)


def _echo_error(label: str, message: str) -> None:
    click.echo(f"wrenchcal: {label}: {one_line(message) or 'failed'}", err=True)


def _raise_terminated(signum: int, frame: object) -> NoReturn:
    raise Terminated()


@contextlib.contextmanager
def _terminate_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`~wrenchcal.errors.Terminated` in the main thread; the old handler comes back after.

    Outside the main thread (an application calling :func:`main` from a thread),
    signal handlers cannot be set and SIGTERM keeps its handler.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class WrenchcalGroup(click.Group):
    """The ``wrenchcal`` group: the one place where errors become exit statuses and one-line messages.

    ========================================  ======  ==========================================
    raised                                    status  printed
    ========================================  ======  ==========================================
    :class:`~wrenchcal.errors.WrenchcalError`  its      ``wrenchcal: <label>: <message>``
    click usage errors (bad value, missing,   2       ``wrenchcal: error: <click's message>``
    unknown option)
    OSError (disk full, permission)           2       ``wrenchcal: error: <file>: <reason>``
    Ctrl-C                                    130     ``wrenchcal: interrupted``
    SIGTERM (``kill``, a scheduler's limit)   143     ``wrenchcal: terminated``
    ========================================  ======  ==========================================

    Ctrl-C and SIGTERM both unwind the command: temporaries are removed, an older
    output is left as it was, and worker processes are stopped.
    """

    command_class = WrenchcalCommand

    def invoke(self, ctx: click.Context) -> Any:
        try:
            with output_transaction():
                return super().invoke(ctx)
        except KeyboardInterrupt:
            raise click.Abort() from None  # before click's own handler prints a blank line

    def main(self, args: Any = None, prog_name: str | None = None, complete_var: str | None = None, standalone_mode: bool = True, **extra: Any) -> Any:
        code = 0
        try:
            with _terminate_on_sigterm():
                result = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
            code = result if isinstance(result, int) else 0  # click.exceptions.Exit's code (--help, --version)
        except click.Abort:
            click.echo("wrenchcal: interrupted", err=True)
            code = EXIT_INTERRUPTED
        except Terminated:
            click.echo("wrenchcal: terminated", err=True)
            code = EXIT_TERMINATED
        except click.ClickException as exc:  # usage errors: bad choice, bad int, range, missing or unknown option
            _echo_error("error", exc.format_message())
            code = EXIT_INPUT
        except WrenchcalError as exc:
            _echo_error(exc.label, str(exc) or type(exc).__name__)
            code = exc.exit_code
        except OSError as exc:
            if exc.errno == errno.EPIPE:  # output piped into `head`: nothing to say
                code = 1
            else:
                where = f"{exc.filename}: " if exc.filename else ""
                _echo_error("error", f"{where}{exc.strerror or exc}")
                code = EXIT_INPUT
        if not standalone_mode:
            return code
        sys.exit(code)


def load_robot_and_params(robot_name: str, params_path: str | None) -> tuple[Robot, np.ndarray]:
    """The robot by name and its parameters (file, or nominal when ``params_path`` is None)."""
    robot = get_robot(robot_name)
    p = robot.params.nominal.copy() if params_path is None else read_parameters(params_path, robot.params, robot.name)
    return robot, p


robot_option = click.option(
    "--robot", "robot_name", default="medrue", show_default=True, metavar="NAME|FILE",
    help=f"Robot: one of the built-in names {', '.join(BUILTIN_ROBOTS)}, or the path of a robot file (.toml naming a URDF or a DH table; docs/robots.md).",
)
seed_option = click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the random generator; the same seed gives the same files.")


@click.group(cls=WrenchcalGroup, invoke_without_command=True, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="wrenchcal")
@click.pass_context
def main(ctx: click.Context) -> None:
    """Calibrate a robot's kinematics from the gravity wrench seen by its own force-torque sensor.

    Without a command, runs `wrenchcal reproduce` on the built-in MedRUE default.
    """
    if ctx.invoked_subcommand is None:
        click.echo(
            f"wrenchcal: no command given: running the MedRUE study (`wrenchcal reproduce`, a few minutes, about 25 MB) into "
            f"{Path('wrenchcal-report').absolute()}; `wrenchcal --help` lists the commands",
            err=True,
        )
        with reproduce.make_context("reproduce", [], parent=ctx) as sub:
            reproduce.invoke(sub)


@main.command()
@click.option("--joints", "joints_path", required=True, type=click.Path(dir_okay=False), help="CSV of joints in the robot's columns (MedRUE: q1_mm, q2_deg, ..., q6_deg; DH arms q1_deg ...; URDF arms <joint>_deg).")
@click.option("--params", "params_path", type=click.Path(dir_okay=False), help="Parameter JSON (default: nominal).")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="Output CSV.")
@robot_option
@reports_input_errors
def forward(joints_path: str, params_path: str | None, out_path: str, robot_name: str) -> None:
    """Evaluate the model for every row of a joint file.

    Writes the joints, the tool centre x_mm, y_mm, z_mm and its orientation as a
    unit quaternion qw, qx, qy, qz (scalar first, qw >= 0; both in the base frame
    of a serial arm, the world frame of the MedRUE), the gravity wrench
    Fx_N ... Tz_Nm (sensor frame) and `valid` (true where the mechanism closes and
    the configuration is inside the joint and workspace limits). Where a mechanism
    cannot close, the position, orientation and wrench cells are empty.
    """
    robot, p = load_robot_and_params(robot_name, params_path)
    as_read, extras, _ = read_joint_table(joints_path, robot.joints.columns)  # a plan, pool or forward output reads too
    q = np.column_stack([as_read[c] for c in robot.joints.columns]) * robot.joints.to_si
    result = robot.forward(q, p)
    computed = {*POSITION_COLUMNS, *QUATERNION_COLUMNS, *WRENCH_COLUMNS, "valid"}
    columns: dict[str, Sequence[object] | np.ndarray] = {"config_id": extras["config_id"]} if "config_id" in extras else {}
    columns.update((c, as_read[c]) for c in robot.joints.columns)
    columns.update((c, text) for c, text in extras.items() if c not in computed and c != "config_id")  # passed through as read
    for k, c in enumerate(POSITION_COLUMNS):
        columns[c] = _cells(result.position[:, k] * 1e3, result.assembled)
    assert result.rotation is not None
    with np.errstate(invalid="ignore"):
        quaternion = quaternion_from_rotation(np.nan_to_num(result.rotation))
    for k, c in enumerate(QUATERNION_COLUMNS):
        columns[c] = _cells(quaternion[:, k], result.assembled)
    for k, c in enumerate(WRENCH_COLUMNS):
        columns[c] = _cells(result.wrench[:, k], result.assembled)
    columns["valid"] = result.valid
    write_table(out_path, columns)
    report_written(f"wrote {out_path}: {len(q)} configurations, {int(result.valid.sum())} valid")


def _cells(values: np.ndarray, defined: np.ndarray) -> list[object]:
    """Floats where defined, empty cells elsewhere."""
    return [float(v) if ok else "" for v, ok in zip(values.tolist(), defined.tolist())]


workers_option = click.option(
    "--workers", type=click.IntRange(min=1), default=1, show_default=True,
    help="Processes for the Monte Carlo: 1 runs in this process, N a local process pool; with --scheduler local the size of a Dask LocalCluster.",
)
scheduler_option = click.option(
    "--scheduler", default=None, metavar="ADDRESS|local",
    help="Run the Monte Carlo on Dask (pip install wrenchcal[dask]): a scheduler address such as tcp://host:8786, or local for a LocalCluster of --workers processes.",
)

pool_size_option = click.option(
    "--pool-size", type=click.IntRange(min=1), default=None, help="Configurations in the whole-workspace pool Ω (default: the robot's workspace data, 40,000 for the MedRUE)."
)


def _set_cache(ctx: click.Context, param: click.Parameter, no_cache: bool) -> None:
    from wrenchcal import cache

    cache.set_enabled(False if no_cache else None)  # None: WRENCHCAL_NO_CACHE decides


no_cache_option = click.option(
    "--no-cache", is_flag=True, expose_value=False, is_eager=True, callback=_set_cache,
    help="Sample the pools and compute their Jacobians afresh, without reading or writing the cache (also: WRENCHCAL_NO_CACHE=1; the folder is $WRENCHCAL_CACHE or the user cache folder).",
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


def _pool(robot: Robot, pool_size: int | None, seed: int, pool_path: str | None, progress: _Progress):
    """Ω: sampled from the robot's workspace data, or the configurations of ``pool_path`` (all valid at nominal)."""
    from wrenchcal.cache import make_pools
    from wrenchcal.workspace import ConfigurationPool, pool_generator

    if pool_path is None:
        click.echo(f"sampling the pool Ω (seed {seed}, the pool `reproduce --seed {seed}` draws)", err=True)
        return make_pools(robot, pool_size, pool_generator(seed), lambda d, t: progress("pool", d, t))[0]
    q, _ = read_joints(pool_path, robot.joints.columns, robot.joints.to_si)
    _, first, counts = np.unique(q, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):  # a repeated configuration adds no information and DETMAX would pick it again
        repeated = np.sort(first[counts > 1])
        raise InputError(
            f"--pool {pool_path}: {int(np.sum(counts - 1))} row(s) repeat an earlier configuration (data rows {', '.join(str(k + 1) for k in repeated[:5])}"
            f"{', …' if repeated.size > 5 else ''} appear more than once); remove the duplicates"
        )
    result = robot.forward(q)
    if not np.all(result.valid):
        bad = np.flatnonzero(~result.valid)
        raise InputError(f"{pool_path}: {bad.size} configuration(s) invalid at nominal parameters (first: data row {bad[0] + 1})")
    return ConfigurationPool("whole", q, result.position, np.zeros((len(q), 3)), np.zeros(len(q), dtype=int), 0)


def _pool_and_identifiability(robot: Robot, pool_size: int | None, seed: int, pool_path: str | None, progress: _Progress):
    """Ω (see :func:`_pool`) with its identifiability analysis and scaled blocks (both kept in the cache)."""
    from wrenchcal.cache import analyse_pool

    whole = _pool(robot, pool_size, seed, pool_path, progress)
    click.echo(f"identification Jacobian and identifiability over {len(whole)} configurations", err=True)
    ident, blocks = analyse_pool(robot, whole, lambda d, t: progress("jacobian", d, t))
    return whole, ident, blocks


TASK_INDEX_CHOICES = ("I", "I_orient")
"""``--index`` values of the task indices (:data:`wrenchcal.design.TASK_INDEX_NAMES`)."""


def _read_targets(robot: Robot, index_name: str, target_path: str | None) -> np.ndarray | None:
    """``--target``'s configurations (T, n_joints) SI, checked valid at nominal; None without ``--target``."""
    if target_path is None:
        return None
    if index_name not in TASK_INDEX_CHOICES:
        raise InputError("--target is used by --index I_orient or --index I only")
    q, _ = read_joints(target_path, robot.joints.columns, robot.joints.to_si)  # rejects unknown columns and empty files
    valid = robot.forward(q).valid
    if not np.all(valid):
        bad = np.flatnonzero(~valid)
        raise InputError(f"--target {target_path}: {bad.size} configuration(s) invalid at nominal parameters (first: data row {bad[0] + 1})")
    return q


def _check_samples(index_name: str, samples: int | None) -> None:
    """``--samples`` only with the task indices (:class:`InputError` otherwise)."""
    if samples is not None and index_name not in TASK_INDEX_CHOICES:
        raise InputError("--samples is used by --index I_orient or --index I only (O1–O5 weigh every wrench row alike)")


def _task_criterion(robot: Robot, blocks, pool_q: np.ndarray, index_name: str, target_path: str | None, pool_size: int | None, seed: int, progress: _Progress, samples: int | None):
    """Index I's or I_orient's criterion over the target configurations (``--target``, else Ω_t of the pool's draw); None for O1–O5."""
    q = _read_targets(robot, index_name, target_path)
    _check_samples(index_name, samples)
    if index_name not in TASK_INDEX_CHOICES:
        return None
    from wrenchcal.task_criterion import task_criterion

    if q is None:
        from wrenchcal.cache import make_pools
        from wrenchcal.workspace import pool_generator

        q = make_pools(robot, pool_size, pool_generator(seed), lambda d, t: progress("pool", d, t))[1].q
    click.echo(f"index {index_name} over {q.shape[0]} target configurations", err=True)
    return task_criterion(robot, index_name, q, blocks, pool_q, augmented=False, samples=samples)


def _run_detmax(blocks: np.ndarray, n_configs: int, index_name: str, seed: int, progress: _Progress, criterion=None):
    """DETMAX with a usable message when ``n`` is too small to identify the parameters (on ``criterion``'s problem for I and I_orient)."""
    from wrenchcal.plan import run_detmax

    if criterion is not None:
        return run_detmax(criterion.blocks, n_configs, index_name, seed, progress, criterion.target, criterion.prior)
    return run_detmax(blocks, n_configs, index_name, seed, progress)


def _print_arm_table(mc: dict) -> None:
    """The arm study's headline on stdout: each error class before and after, and what gravity cannot correct."""
    click.echo(f"over {mc['robots']} simulated robots (mean of each robot's RMS over the target poses):")
    click.echo(f"  {'error':38s} {'before':>10s} {'after':>10s} {'floor':>10s}  robots worse")
    for key, label, unit, digits in (
        ("orientation_deg", "TCP orientation", "°", 4),
        ("orientation_no_heading_deg", "TCP orientation, heading removed", "°", 4),
        ("position_mm", "TCP position", "mm", 3),
    ):
        row = mc[key]
        worse = mc["share_worse"][key.rsplit("_", 1)[0]]
        click.echo(
            f"  {label + ' (' + unit + ')':38s} {row['before']['mean']:10.{digits}f} {row['after']['mean']:10.{digits}f} {row['floor']['mean']:10.{digits}f}  {100 * worse:5.0f} %"
        )
    payload, bias = mc["payload"], mc["bias"]
    click.echo(f"  {'payload mass (g, RMS)':38s} {payload['mass_g']['before']['rms']:10.3f} {payload['mass_g']['after']['rms']:10.3f}")
    click.echo(f"  {'payload CoG (mm, RMS)':38s} {payload['cog_mm']['before']['rms']:10.3f} {payload['cog_mm']['after']['rms']:10.3f}")
    click.echo(f"  {'sensor bias force (N, RMS)':38s} {bias['force_N']['before']['rms']:10.4f} {bias['force_N']['after']['rms']:10.4f}")
    click.echo(f"  {'sensor bias torque (N·m, RMS)':38s} {bias['torque_Nm']['before']['rms']:10.5f} {bias['torque_Nm']['after']['rms']:10.5f}")
    click.echo(
        "floor: what no gravity-only calibration can correct — translations, heading about gravity and the individual "
        "offsets of parallel joints; payload, bias, mounting tilt, link twists and wrist offsets are identified."
    )


def _identifiability_document(robot: Robot, ident, n_configs: int, why: dict[str, str] | None = None) -> dict:
    return {"robot": robot.name, "configurations": n_configs, "parameters": len(robot.params)} | ident.as_dict(why)


@main.command()
@robot_option
@pool_size_option
@no_cache_option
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
    from wrenchcal.explain import explain_eliminated

    why = explain_eliminated(robot, whole.q, ident, robot.params.names)
    document = _identifiability_document(robot, ident, len(whole), why)
    click.echo(f"{ident.rank} of {len(robot.params)} parameters identifiable; condition number of the scaled Jacobian {ident.condition_after:.4g}")
    click.echo("identifiable: " + " ".join(ident.identifiable_names))
    for e in ident.eliminated:
        click.echo(f"eliminated: {e.name:8s} {e.reason}: {why.get(e.name, '')}".rstrip(": "))
    click.echo("gravity sees orientation only: translations, heading about gravity and the individual offsets of parallel joints stay invisible")
    if json_path is not None:
        write_json(json_path, document)


@main.command()
@click.option(
    "--index", "index_name", default="O1", show_default=True, type=click.Choice(["O1", "O2", "O3", "O4", "O5", *TASK_INDEX_CHOICES]),
    help="Observability index to maximise; I: minimise the mean predicted TCP position variance over the target configurations; I_orient: the TCP orientation variance (serial arms).",
)
@click.option("--target", "target_path", type=click.Path(dir_okay=False), help="--index I or I_orient: the target configurations (joint CSV; default: the robot's target workspace Ω_t).")
@click.option(
    "--samples", "samples", type=click.IntRange(min=1), default=None,
    help="--index I or I_orient: samples per pose of the recording (default 50, simulate-recording's); the index is the predicted RMS tool error, mm or deg.",
)
@click.option("--n", "n_configs", default=100, show_default=True, type=click.IntRange(min=1), help="Calibration configurations to choose.")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="CSV of the chosen configurations (pool_row and joints).")
@click.option("--pool-out", "pool_out", type=click.Path(dir_okay=False), help="Also write the pool Ω as CSV.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the index history, identifiable set and final O1–O5 as JSON.")
@click.option("--pool", "pool_path", type=click.Path(dir_okay=False), help="Choose from the configurations of this joint CSV instead of sampling Ω.")
@click.option(
    "--refine", "refine", is_flag=True,
    help="After DETMAX, move every chosen pose continuously within the joint and workspace limits to improve the index further (O1, I, I_orient; docs/design_selection.md).",
)
@robot_option
@pool_size_option
@no_cache_option
@seed_option
@reports_input_errors
def select(
    index_name: str, target_path: str | None, samples: int | None, n_configs: int, out_path: str, pool_out: str | None, json_path: str | None, pool_path: str | None,
    refine: bool, robot_name: str, pool_size: int | None, seed: int,
) -> None:
    """Choose calibration configurations by DETMAX on an observability index (paper §4.1).

    --index I / I_orient minimise the predicted RMS tool position (mm) /
    orientation (deg) error over the target configurations instead, with the
    sensor noise of simulate-recording, --samples per pose and the robot's
    tolerances as prior (docs/design_selection.md).

    --refine then moves the chosen poses off the pool, within the joint and
    workspace limits, while the same criterion strictly improves; the file's
    pool_row is the row each pose started from.
    """
    _check_samples(index_name, samples)
    if refine:
        from wrenchcal.refine import check_refine_index

        check_refine_index(index_name)
    robot = get_robot(robot_name)
    progress = _Progress()
    whole, ident, blocks = _pool_and_identifiability(robot, pool_size, seed, pool_path, progress)
    if n_configs > len(whole):
        raise InputError(f"--n {n_configs} is larger than the pool ({len(whole)} configurations)")
    needed = -(-ident.rank // 6)
    if n_configs < needed:
        raise InputError(f"--n {n_configs} is too small: {ident.rank} identifiable parameters need at least {needed} configurations (6 wrench rows each)")
    criterion = _task_criterion(robot, blocks, whole.q, index_name, target_path, pool_size, seed, progress, samples)
    click.echo(f"DETMAX on {index_name}: {n_configs} of {len(whole)} configurations, {ident.rank} identifiable parameters", err=True)
    result = _run_detmax(blocks.blocks, n_configs, index_name, seed, progress, criterion)
    to_file = robot.joints.to_si
    chosen = np.asarray(result.indices)
    value = result.value
    chosen_q = whole.q[chosen]
    refinement = None
    if refine:
        from wrenchcal.refine import refine_selection

        click.echo(f"refining the {n_configs} poses beyond the pool on {index_name}", err=True)
        refinement = refine_selection(
            robot, blocks.free, blocks.scale, chosen_q, index_name, criterion, progress=lambda it, v: progress(f"refine {index_name}", it, 0, f"{index_name} = {v:.6g}")
        )
        click.echo(refinement.comment(), err=True)
        chosen_q, value = refinement.result.q, refinement.result.value
    columns = {"pool_row": chosen.tolist()} | {c: chosen_q[:, k] / to_file[k] for k, c in enumerate(robot.joints.columns)}
    unit = "" if criterion is None else f" {criterion.unit}"
    how = "DETMAX" if refinement is None else "DETMAX, then refined beyond the pool"
    comments = [f"robot: {robot.name}", f"index: {index_name} = {value!r}{unit} ({how}, {n_configs} of {len(whole)})"]
    if refinement is not None:
        comments.append(refinement.comment())
    if criterion is not None:
        comments.append(criterion.sentence(value))
        click.echo(criterion.sentence(value), err=True)
    write_table(out_path, columns, comments=comments)
    if pool_out is not None:
        pool_columns = {c: whole.q[:, k] / to_file[k] for k, c in enumerate(robot.joints.columns)}
        pool_columns |= {c: whole.position[:, k] * 1e3 for k, c in enumerate(POSITION_COLUMNS)}
        write_table(pool_out, pool_columns, comments=[f"robot: {robot.name}", f"pool: {len(whole)} configurations, seed {seed}"])
    if json_path is not None:
        selection = result.as_dict()
        # the keys in the file's order: robot, index, n, pool_size, seed, then the selection's own, then identifiability
        document = {"robot": robot.name, "index": selection.pop("index"), "n": n_configs, "pool_size": len(whole), "seed": seed}
        prediction = {} if criterion is None else {"prediction": criterion.as_dict(value)}
        refined = {} if refinement is None else {"refine": refinement.as_dict(robot.joints.columns, to_file)}
        write_json(json_path, document | selection | prediction | refined | {"identifiability": _identifiability_document(robot, ident, len(whole))})
    report_written(f"{result.message}; wrote {out_path}")



plan_index_option = click.option(
    "--index", "index_name", default="O1", show_default=True, type=click.Choice(["O1", "O2", "O3", "O4", "O5", *TASK_INDEX_CHOICES]),
    help="Observability index to maximise; I / I_orient: minimise the mean predicted TCP position / orientation (serial arms) variance over the target configurations.",
)


@main.command()
@click.option("--n", "n_configs", default=60, show_default=True, type=click.IntRange(min=1), help="Configurations to visit (the README's examples use 60).")
@plan_index_option
@click.option("--target", "target_path", type=click.Path(dir_okay=False), help="--index I or I_orient: the target configurations (joint CSV; default: the target workspace Ω_t drawn with the pool).")
@click.option(
    "--samples", "samples", type=click.IntRange(min=1), default=None,
    help="--index I or I_orient: samples per pose the recording will take (default 50, simulate-recording's); the index is the predicted RMS tool error, mm or deg.",
)
@click.option(
    "--out", "out_path", required=True, type=OutputFile(side_files=lambda out: {"holdout": plan_holdout_path(out)} | plan_sizing_paths(out)),
    help="Plan CSV: config_id and joint targets, in visiting order (with --holdout, OUT's stem + _holdout.csv too; with --target-accuracy, _sizing.csv and _sizing.png).",
)
@click.option(
    "--holdout", "holdout", type=click.IntRange(min=0), default=0, show_default=True,
    help="Also write this many held-out configurations, disjoint from the plan and far from it (farthest-point in the joint space), for `validate`.",
)
@click.option("--pool", "pool_path", type=click.Path(dir_okay=False), help="Choose from the configurations of this joint CSV instead of sampling Ω.")
@click.option(
    "--fit", "fit", type=click.Choice(["all", "payload"]), default="all", show_default=True,
    help="What the recording is for (as calibrate --fit): payload plans for bias, tool mass and CoG and mounting tilt only (a handful of poses).",
)
@click.option(
    "--target-accuracy", "target_accuracy", type=str, default=None,
    help="Pick --n and the samples per pose for this predicted RMS tool error over the target workspace: '1.0' or '1.0mm' (position), '0.05deg' (orientation, serial arms). "
    "Prints the table of predicted error against poses and samples and the recording time, writes it to OUT's stem + _sizing.csv and _sizing.png "
    "(with --index I|I_orient: sized by DETMAX on that index, O1's curve beside it); exits 4 when gravity alone cannot reach it (the sizing files are written, the plan is not).",
)
@click.option(
    "--refine", "refine", is_flag=True,
    help="After DETMAX, move every chosen pose continuously within the joint and workspace limits to improve the index further, then order them (O1, I, I_orient; docs/design_selection.md).",
)
@robot_option
@pool_size_option
@no_cache_option
@seed_option
@reports_input_errors
def plan(
    n_configs: int, index_name: str, target_path: str | None, samples: int | None, out_path: str, holdout: int, pool_path: str | None, fit: str, target_accuracy: str | None,
    refine: bool, robot_name: str, pool_size: int | None, seed: int,
) -> None:
    """The calibration configurations to visit, ordered to keep joint travel short.

    DETMAX on the chosen index over the parameters a recorded calibration
    identifies (kinematics, sensor bias, tool mass and centre of gravity), then a
    nearest-neighbour + 2-opt order on the move time.

    Move times are in seconds: between two configurations, the slowest joint's
    |Δq| / speed, with the joint speeds of the robot's workspace data ([motion]
    in its robot file; MedRUE: q1 50 mm/s, q2–q5 30 °/s, q6 60 °/s; ur5e and
    panda: 60 °/s every joint). The speeds used are printed with the total move
    time, which the plan's comments also give.
    """
    from wrenchcal.plan import make_plan

    _check_samples(index_name, samples)
    if samples is not None and target_accuracy is not None:
        raise InputError("--target-accuracy chooses the samples per pose: drop --samples")
    if refine:
        from wrenchcal.refine import check_refine_index

        check_refine_index(index_name)
    robot = get_robot(robot_name)
    progress = _Progress()
    pool = None if pool_path is None else _pool(robot, pool_size, seed, pool_path, progress).q
    target_q = _read_targets(robot, index_name, target_path)
    sizing_comments: list[str] = []
    if target_accuracy is not None:
        n_configs, samples, sizing_comments = _size_plan(robot, target_accuracy, fit, pool, pool_size, seed, index_name, target_q, out_path)
        samples = samples if index_name in TASK_INDEX_CHOICES else None
    result = make_plan(
        robot, n_configs, index_name, seed, pool=pool, pool_size=pool_size, progress=progress, log=lambda line: click.echo(line, err=True), fit=fit, target_q=target_q,
        samples=samples, refine=refine,
    )
    write_table(out_path, result.columns(), comments=result.comments() + sizing_comments)
    if holdout:
        from wrenchcal.plan import holdout_configurations, plan_pool

        pool_q = plan_pool(robot, pool_size, seed) if pool is None else pool
        held = holdout_configurations(robot, pool_q, result.q, holdout)
        columns = {"config_id": [f"h{k + 1:03d}" for k in range(len(held))]} | {c: held[:, k] / robot.joints.to_si[k] for k, c in enumerate(robot.joints.columns)}
        holdout_path = plan_holdout_path(out_path)
        write_table(holdout_path, columns, comments=[f"robot: {robot.name}", f"{holdout} held-out configurations for {Path(out_path).name}: disjoint from it, far from it (farthest-point)"])
        report_written(f"wrote {holdout_path}: {holdout} held-out configurations")
    if isinstance(robot, GravityRobot):
        speeds = robot.joint_speeds / robot.joints.to_si
        click.echo("move times use the joint speeds " + ", ".join(f"{c.rsplit('_', 1)[0]} {v:g} {c.rsplit('_', 1)[-1]}/s" for c, v in zip(robot.joints.columns, speeds)), err=True)
    report_written(f"wrote {out_path}: {result.message}")


def parse_target_accuracy(text: str) -> tuple[float, str]:
    """``"1.0"``/``"1.0mm"`` → ``(1.0, "position")``, ``"0.05deg"`` → ``(0.05, "orientation")`` (:class:`InputError` otherwise)."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(mm|deg)?\s*", text)
    value = float(match.group(1)) if match else float("nan")
    if match is None or not (value > 0 and math.isfinite(value)):
        raise InputError(f"--target-accuracy {text!r}: give a positive number in mm ('1.0', '1.0mm') or degrees ('0.05deg')")
    return value, ("orientation" if match.group(2) == "deg" else "position")


def plan_sizing_paths(out_path: str | os.PathLike[str]) -> dict[str, Path]:
    """Where ``plan --target-accuracy`` writes its table and figure: OUT's stem + ``_sizing.csv``, ``_sizing.png``."""
    out = Path(out_path)
    return {"sizing_csv": out.with_name(out.stem + "_sizing.csv"), "sizing_png": out.with_name(out.stem + "_sizing.png")}


def _size_plan(
    robot: Robot, text: str, fit: str, pool: np.ndarray | None, pool_size: int | None, seed: int, index_name: str, target_q: np.ndarray | None, out_path: str
) -> tuple[int, int, list[str]]:
    """``plan --target-accuracy``: print the sizing table, write ``_sizing.csv`` and ``_sizing.png``; return the chosen ``--n``, samples and the plan file's comment lines.

    The sizing index is O1 (also for O2–O5, as ever), or I / I_orient with ``--index I|I_orient``,
    with O1's curve predicted beside it for comparison.
    The target is ``--target``, else for I / I_orient the Ω_t their plan is made for, else the verdict's Ω_t.
    """
    from wrenchcal.cache import recording_scaled_blocks
    from wrenchcal.calibrate import CalibrateSettings, accuracy_pools, select_parameters
    from wrenchcal.design import INDEX_I, INDEX_I_ORIENT
    from wrenchcal.plan import plan_pool
    from wrenchcal.report.sizing_figure import sizing_png
    from wrenchcal.sizing import DESIGN_SAMPLES, size_recording
    from wrenchcal.task_criterion import task_criterion

    target, quantity = parse_target_accuracy(text)
    if fit != "all":
        raise InputError("--target-accuracy sizes a kinematic calibration: use it with --fit all")
    task = INDEX_I if quantity == "position" else INDEX_I_ORIENT
    if index_name in TASK_INDEX_CHOICES and index_name != task:
        unit = "mm ('1.0')" if index_name == INDEX_I else "degrees ('0.05deg')"
        raise InputError(f"--index {index_name} sizes for the TCP {'position' if index_name == INDEX_I else 'orientation'}: give --target-accuracy in {unit}, or use --index {task}")
    pool_q = plan_pool(robot, pool_size, seed) if pool is None else pool
    free = select_parameters(robot, CalibrateSettings(seed=seed), fit, explain=False).free
    if target_q is None:
        target_q = plan_pool(robot, pool_size, seed, target=True) if index_name in TASK_INDEX_CHOICES else accuracy_pools(robot, seed)[1].q[:1000]
    scaled = recording_scaled_blocks(robot, pool_q, free)
    # O1 sizing as ever; with --index I|I_orient, DETMAX on it and O1's curve beside it (the I curve beside
    # O1's by default would cost about 5x the O1 sizing's CPU: docs/calibration.md)
    index, compare_with = (task, "O1") if index_name in TASK_INDEX_CHOICES else ("O1", None)
    criteria = {task: task_criterion(robot, task, target_q, scaled, pool_q, augmented=True, samples=DESIGN_SAMPLES)} if compare_with else {}
    click.echo(f"sizing: DETMAX on {index}" + (f", and on {compare_with} for comparison" if compare_with else "") + f", over {len(target_q)} target configurations", err=True)
    sizing = size_recording(robot, target, quantity, pool_q, target_q, free, scaled.blocks, seed, index=index, compare=compare_with, criteria=criteria)
    for line in sizing.table_lines():
        click.echo(line)
    sides = plan_sizing_paths(out_path)
    write_table(sides["sizing_csv"], sizing.columns(), comments=[f"robot: {robot.name}", *sizing.table_lines()[:1], f"floor: {sizing.floor!r} {sizing.unit}", f"target: {target!r} {sizing.unit}"])
    with atomic_write(sides["sizing_png"], "wb") as stream:
        stream.write(sizing_png(sizing))
    report_written(f"wrote {sides['sizing_csv']} and {sides['sizing_png'].name}")
    if sizing.choice is None:
        raise VerdictError(
            f"gravity alone cannot reach {target:g} {sizing.unit} RMS {quantity}: the floor is {sizing.floor:.3g} {sizing.unit}, "
            f"set by parameters the wrench cannot see: {sizing.limiting_text()}"
        )
    choice = sizing.choice
    line = (
        f"target {target:g} {sizing.unit} RMS {quantity}: {choice.n} poses x {choice.samples} samples per pose, predicted {choice.predicted:.3g} {sizing.unit}, "
        f"recording about {choice.recording_time_s:.0f} s (sensor noise only: a real recording does worse)"
    )
    click.echo(line)
    return choice.n, choice.samples, [line]


def plan_holdout_path(out_path: str | os.PathLike[str]) -> Path:
    """Where ``plan --holdout`` writes: OUT's stem + ``_holdout.csv``."""
    out = Path(out_path)
    return out.with_name(out.stem + "_holdout.csv")


#: Most samples `simulate-recording` writes (configurations × --samples): a CSV of about 150 MB.
MAX_SIMULATED_SAMPLES = 1_000_000


@main.command("simulate-recording")
@click.option("--plan", "plan_path", required=True, type=click.Path(dir_okay=False), help="Plan CSV (config_id and joints), e.g. from `wrenchcal plan`.")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="Recorded-data CSV to write.")
@click.option("--truth-out", "truth_path", type=click.Path(dir_okay=False), help="Also write the simulated robot (parameters and mean sensor bias) as a parameter file.")
@click.option("--samples", default=50, show_default=True, type=click.IntRange(min=1), help="Samples per configuration.")
@click.option("--actual", "actual_path", type=click.Path(dir_okay=False), help="Simulate this robot (a parameter file with sensor_bias, or a --truth-out, whose start bias is used) instead of drawing one.")
@robot_option
@seed_option
@reports_input_errors
def simulate_recording_command(plan_path: str, out_path: str, truth_path: str | None, samples: int, actual_path: str | None, robot_name: str, seed: int) -> None:
    """A realistic recording from a simulated robot, to try the whole loop without hardware.

    The simulated robot is drawn from the robot's tolerances (every parameter,
    normal with the tolerance as sigma: the prior calibrate assumes; the tool's
    CoG within ±2 mm and mass within ±10 g),
    a sensor bias that drifts slowly, per-sample noise, a few spikes (a touch)
    and a few configurations offset by a constant pull (a cable).
    """
    from wrenchcal.checks import MAX_WRENCH
    from wrenchcal.recording import write_recording
    from wrenchcal.simulate import simulate_plan

    robot = get_robot(robot_name)
    numbers, texts, _ = read_joint_table(plan_path, robot.joints.columns, required=("config_id",))
    q = np.column_stack([numbers[c] for c in robot.joints.columns]) * robot.joints.to_si
    ids = tuple(texts["config_id"])
    if len(set(ids)) != len(ids):
        raise InputError(f"{plan_path}: duplicate config_id")
    if not np.all(robot.forward(q).valid):
        raise InputError(f"{plan_path}: holds configurations that are invalid at nominal parameters")
    if len(q) * samples > MAX_SIMULATED_SAMPLES:
        raise InputError(f"--samples {samples} x {len(q)} configurations of {plan_path} is over {MAX_SIMULATED_SAMPLES:,} samples; simulate fewer")
    actual = None
    if actual_path is not None:
        p_actual = read_parameters(actual_path, robot.params, robot.name)
        bias = read_sensor_bias(actual_path, WRENCH_COLUMNS)
        start_bias = read_start_bias(actual_path)
        if start_bias is not None:
            bias = start_bias  # a --truth-out file: its sensor_bias is the mean over its own recording
        seen = robot.forward(q, p_actual)
        if not np.all(seen.assembled):
            bad = [ids[k] for k in np.flatnonzero(~seen.assembled)]
            raise InputError(f"--actual {actual_path}: this robot cannot assemble {len(bad)} of the {len(q)} configurations of {plan_path}: {format_items(bad, 5)}")
        if not np.any(seen.valid):
            raise InputError(f"--actual {actual_path}: this robot is outside its workspace limits in every configuration of {plan_path}")
        if not np.all(np.abs(seen.wrench) <= MAX_WRENCH):
            raise InputError(f"--actual {actual_path}: this robot's gravity wrench exceeds ±{MAX_WRENCH:g} N (check m_kg and the centre of gravity)")
        actual = (p_actual, bias)
    sim = simulate_plan(robot, q, ids, samples=samples, seed=seed, actual=actual)  # after the checks of --actual: they fail fast
    if truth_path is not None:
        write_json(truth_path, sim.truth_document(robot, description=f"simulated robot behind {Path(out_path).name} (seed {seed})"))
    write_recording(out_path, sim.recording, robot, comments=[f"robot: {robot.name}", f"simulated recording of {plan_path} (seed {seed})"])
    report_written(f"wrote {out_path}: {len(q)} configurations x {samples} samples")


def calibration_side_files(out_path: str | os.PathLike[str]) -> dict[str, Path]:
    """The files `calibrate --out OUT` writes beside OUT: OUT's stem + ``_residuals.csv``, ``_accuracy.csv``, ``_report.md``,
    ``_report.html`` and the report's figures (``_before_after.png``, ``_residuals.png``, ``_parameters.png``,
    ``_correlation.png``, ``_accuracy.png``; keys ``figure_*``)."""
    out = Path(out_path)
    return {
        "residuals": out.with_name(out.stem + "_residuals.csv"),
        "accuracy": out.with_name(out.stem + "_accuracy.csv"),
        "report_md": out.with_name(out.stem + "_report.md"),
        "report_html": out.with_name(out.stem + "_report.html"),
        "figure_before_after": out.with_name(out.stem + "_before_after.png"),
        "figure_residuals": out.with_name(out.stem + "_residuals.png"),
        "figure_parameters": out.with_name(out.stem + "_parameters.png"),
        "figure_correlation": out.with_name(out.stem + "_correlation.png"),
        "figure_accuracy": out.with_name(out.stem + "_accuracy.png"),
    }


def _remove_stale_figures(out_path: str, paths: list[Path]) -> None:
    """``calibrate --no-figures``: remove the PNGs named after OUT's stem that an earlier run left (run once the new files are in place).

    A file that cannot be removed is named on stderr and left; the run goes on (its other files are written).
    """
    removed, kept = [], []
    for path in paths:
        if not path.is_file():  # none, or a folder (refused earlier), or a dangling link
            continue
        try:
            path.unlink()
            removed.append(path.name)
        except OSError as exc:
            kept.append(f"{path.name} ({exc.strerror or exc})")
    if removed:
        click.echo(f"removed {len(removed)} figure(s) named after {Path(out_path).name}'s stem, left by an earlier run (--no-figures): {format_items(removed)}", err=True)
    if kept:
        click.echo(f"could not remove {len(kept)} figure(s) of an earlier run, which do not match the new files: {format_items(kept)}", err=True)


@main.command()
@click.option("--data", "data_path", required=True, type=click.Path(dir_okay=False), help="Recorded-data CSV (config_id, joints, Fx_N … Tz_Nm, optional t_s).")
@click.option(
    "--out", "out_path", required=True, type=OutputFile(side_files=lambda out: calibration_side_files(out)),
    help="Calibrated parameter file (JSON); beside it, OUT's stem + _residuals.csv, _accuracy.csv, _report.md, _report.html and the report's five PNGs "
    "(_accuracy, _before_after, _correlation, _parameters, _residuals).",
)
@click.option("--params", "params_path", type=click.Path(dir_okay=False), help="Start parameters (default: nominal).")
@click.option("--keep-outliers", is_flag=True, help="Keep flagged configurations in the final fit.")
@click.option(
    "--fit", "fit", type=click.Choice(["all", "payload"]), default="all", show_default=True,
    help="all: everything the recording can identify; payload: the kinematics stay, only bias, tool mass and CoG and mounting tilt are fitted (a few poses suffice).",
)
@click.option("--no-prior", "no_prior", is_flag=True, help="Plain least squares of the identifiable parameters, without the robot's tolerances as a prior (the verdict still judges it with the prior).")
@click.option("--strict", is_flag=True, help="Exit with status 4 on an 'inconclusive' verdict too (default: only 'not_better' and 'inconsistent').")
@click.option(
    "--no-figures", "no_figures", is_flag=True,
    help="Write the report without its five PNGs (they take about two thirds of the command's time); PNGs named after OUT's stem that an earlier run left "
    "are removed once the new files are in place (not at all when they cannot be), so that none is left that does not match them.",
)
@robot_option
@no_cache_option
@click.option(
    "--seed", type=click.IntRange(min=0), default=0, show_default=True,
    help="Seed of the configurations drawn from the robot's workspace: the 2,000-configuration reference pool that decides what the recording can "
    "identify, and the pools (4,000 and Ω_t) the predicted accuracy is computed over. The fit itself draws nothing; the same seed gives the same files.",
)
@reports_input_errors
def calibrate(data_path: str, out_path: str, params_path: str | None, keep_outliers: bool, fit: str, no_prior: bool, strict: bool, no_figures: bool, robot_name: str, seed: int) -> None:
    """Identify the robot's parameters, the sensor bias and the tool's mass and CoG from a recording.

    Gravity sees orientation only: translations, heading about gravity and the
    individual offsets of parallel joints keep their start values (the output's
    calibration.not_identified says why, parameter by parameter); payload, bias,
    mounting tilt, link twists and wrist offsets are identified.

    Writes OUT (parameter file with sensor_bias, standard errors, 95% intervals and
    the fit's summary) and, with OUT's stem: `_residuals.csv` (per configuration),
    `_accuracy.csv` (predicted position error per workspace configuration),
    `_report.md` / `_report.html` and the report's figures `_accuracy.png`,
    `_before_after.png`, `_correlation.png`, `_parameters.png`, `_residuals.png`
    (not with --no-figures). A fit that is rank-deficient or does not converge writes nothing and exits
    with status 3.

    The fit is maximum a posteriori: the robot's tolerances (robot file
    [tolerances]) are its prior (--no-prior: plain least squares). The verdict
    (calibration.verdict) compares the predicted tool error of the drawing and of
    the calibrated robot over the target workspace: improves, inconclusive (exit
    0), not_better or inconsistent (plausibility checks failed: frozen sensor,
    unit errors, implausible mass or CoG; exit 4, the files are still written).
    """
    from wrenchcal.calibrate import calibrate_recording
    from wrenchcal.recording import read_recording
    from wrenchcal.report.calibration_report import ACCURACY_TABLE_COMMENT, RESIDUAL_TABLE_COMMENT, accuracy_columns

    robot, p_start = load_robot_and_params(robot_name, params_path)
    recording = read_recording(data_path, robot)
    # CalibrationFailed: exit status 3, nothing written
    result = calibrate_recording(
        robot, recording, p_start, fit=fit, keep_outliers=keep_outliers, seed=seed, data_path=data_path, log=lambda line: click.echo(line, err=True), prior=not no_prior
    )
    sides = calibration_side_files(out_path)
    residual_path = sides["residuals"]
    write_table(residual_path, result.residual_columns(robot), comments=[f"robot: {robot.name}", RESIDUAL_TABLE_COMMENT])
    write_table(sides["accuracy"], accuracy_columns(result.predicted), comments=[f"robot: {robot.name}", ACCURACY_TABLE_COMMENT])
    write_json(Path(out_path), result.as_dict())
    figure_paths = {key: path for key, path in sides.items() if key.startswith("figure_")}
    document = result.report(residual_path.name, robot, None if no_figures else figure_paths, sides["accuracy"].name)
    with atomic_write(sides["report_md"]) as stream:
        stream.write(document.to_markdown())
    with atomic_write(sides["report_html"]) as stream:
        stream.write(document.to_html())
    if no_figures:  # once the new files are in place: a failed commit leaves the earlier run whole, figures included
        after_commit(partial(_remove_stale_figures, out_path, list(figure_paths.values())))
    report_written(f"calibrated: {result.message}; wrote {out_path}")
    verdict = result.verdict
    if verdict.fails or (strict and verdict.verdict == "inconclusive"):
        raise VerdictError(f"{verdict.verdict}: {verdict.reason} (files written, marked)")


@main.command()
@click.option("--params", "params_path", required=True, type=click.Path(dir_okay=False), help="Calibrated parameter file.")
@click.option("--data", "data_path", required=True, type=click.Path(dir_okay=False), help="Held-out recorded-data CSV.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the statistics as JSON.")
@robot_option
@reports_input_errors
def validate(params_path: str, data_path: str, json_path: str | None, robot_name: str) -> None:
    """Wrench residuals on held-out data: before (nominal, no bias), with the bias alone, and after calibration.

    The mean of each configuration's samples (spikes dropped as in `calibrate`) is
    compared with the model; the median is given beside the mean and max because a
    held-out recording may hold outliers of its own.
    """
    from wrenchcal.recording import read_recording
    from wrenchcal.validate import validate_recording

    robot, p = load_robot_and_params(robot_name, params_path)
    bias = read_sensor_bias(params_path, WRENCH_COLUMNS)
    if not np.any(bias):
        click.echo(f"warning: {params_path} has no sensor_bias; validating with zero bias", err=True)
    result = validate_recording(robot, p, bias, read_recording(data_path, robot), params_path=params_path, data_path=data_path)  # reads calibration.poses from params_path
    overlap = result.document.get("holdout_overlap")
    if overlap is not None and overlap["coinciding"]:
        click.echo(
            f"warning: {overlap['coinciding']} of {overlap['of']} configurations of {data_path} coincide with poses of the calibration (within 0.5° / 0.5 mm): "
            "they do not test it independently (wrenchcal plan --holdout N writes disjoint ones)",
            err=True,
        )
    for line in result.table_lines():
        click.echo(line)
    if json_path is not None:
        write_json(json_path, result.as_dict())


def _stillness_speed_options(command: F) -> F:
    """``--max-speed-mm-s``, ``--max-speed-deg-s`` and ``--min-samples`` of ``bag2csv`` and ``still`` (StillnessSettings' defaults)."""
    for option in (
        click.option("--min-samples", type=click.IntRange(min=1), default=10, show_default=True, help="Fewest wrench samples a still window needs to become a configuration."),
        click.option("--max-speed-deg-s", type=float, default=None, help="Speed below which a revolute joint is still, °/s.  [default: 0.2865, i.e. 5 mrad/s]"),
        click.option("--max-speed-mm-s", type=float, default=None, help="Speed below which a prismatic joint is still, mm/s.  [default: 1]"),
    ):
        command = option(command)
    return command


@main.command()
@click.option("--bag", "bag_path", required=True, type=click.Path(), help="ROS 1 .bag file or ROS 2 bag folder.")
@click.option("--joint-topic", required=True, help="sensor_msgs/JointState topic, e.g. /joint_states.")
@click.option("--wrench-topic", required=True, help="geometry_msgs/WrenchStamped topic (sensor frame), e.g. /ft_sensor/wrench.")
@click.option("--joint-names", help="Comma-separated JointState names of the robot's joints, in robot order (default: the robot's controller names, robot.joints.message_names).")
@click.option("--settle-s", type=float, default=0.5, show_default=True, help="Time skipped at the start of each still window, s.")
@click.option("--min-still-s", type=float, default=1.0, show_default=True, help="Shortest still window, s.")
@click.option("--max-gap-s", type=float, default=math.inf, show_default=True, help="Longest gap between JointState messages inside a still window, s (inf: no limit).")
@click.option("--speed-span-s", type=float, default=0.1, show_default=True, help="Time span over which joint speed is measured, s.")
@_stillness_speed_options
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="Recorded-data CSV to write.")
@robot_option
@reports_input_errors
def bag2csv(
    bag_path: str, joint_topic: str, wrench_topic: str, joint_names: str | None, settle_s: float, min_still_s: float, max_gap_s: float,
    speed_span_s: float, max_speed_mm_s: float | None, max_speed_deg_s: float | None, min_samples: int, out_path: str, robot_name: str,
) -> None:
    """Convert a ROS bag to the recorded-data CSV: one configuration per window where the robot stands still.

    A window is still while every joint moves slower than --max-speed-mm-s /
    --max-speed-deg-s (measured over --speed-span-s) for at least --min-still-s;
    its first --settle-s are skipped. The thresholds used are written in the
    output's `# stillness:` comment line.
    """
    from wrenchcal.recording import bag_to_recording, write_recording

    robot = get_robot(robot_name)
    names = None if joint_names is None else tuple(name.strip() for name in joint_names.split(","))
    settings = _stillness_settings(
        min_still_s=min_still_s, settle_s=settle_s, max_gap_s=max_gap_s, speed_span_s=speed_span_s, min_samples=min_samples,
        max_joint_speed=_still_speeds(max_speed_mm_s, max_speed_deg_s),
    )
    recording = bag_to_recording(bag_path, robot, joint_topic=joint_topic, wrench_topic=wrench_topic, joint_names=names, settings=settings)
    write_recording(out_path, recording, robot, comments=[f"robot: {robot.name}", f"from ROS bag {Path(bag_path).name}: {joint_topic}, {wrench_topic}"])
    report_written(f"wrote {out_path}: {len(recording.config_ids)} still windows, {len(recording.sample_config)} wrench samples")


class _StillnessOptions(TypedDict, total=False):
    """The :class:`~wrenchcal.recording.StillnessSettings` fields set from the command line."""

    min_still_s: float
    settle_s: float
    max_gap_s: float
    speed_span_s: float
    min_samples: int
    max_joint_speed: dict[str, float]


def _still_speeds(max_speed_mm_s: float | None, max_speed_deg_s: float | None) -> dict[str, float]:
    """``StillnessSettings.max_joint_speed`` (SI: m/s, rad/s) from the options in mm/s and °/s; None keeps the default (1 mm/s, 5 mrad/s)."""
    from wrenchcal.recording import StillnessSettings

    speeds = dict(StillnessSettings().max_joint_speed)
    if max_speed_mm_s is not None:
        speeds["length"] = max_speed_mm_s * 1e-3
    if max_speed_deg_s is not None:
        speeds["angle"] = math.radians(max_speed_deg_s)
    return speeds


def _stillness_settings(**options: Unpack[_StillnessOptions]):
    """:class:`~wrenchcal.recording.StillnessSettings` from command-line options; a bad value is an :class:`InputError`."""
    from wrenchcal.recording import StillnessSettings

    try:
        return StillnessSettings(**options)
    except ValueError as exc:
        names = ", ".join("--max-speed-mm-s, --max-speed-deg-s" if name == "max_joint_speed" else "--" + name.replace("_", "-") for name in options)
        raise InputError(f"{names}: {exc}") from None


@main.command()
@click.option("--joints", "joints_path", required=True, type=click.Path(dir_okay=False), help="Joint log CSV: t (or t_s) in s and the robot's joint columns (q1_mm, q2_deg, ...), or the --joint-columns in rad/m.")
@click.option("--wrench", "wrench_path", required=True, type=click.Path(dir_okay=False), help="Wrench log CSV on the same time base: t (or t_s) in s and Fx_N, Fy_N, Fz_N, Tx_Nm, Ty_Nm, Tz_Nm.")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="Recorded-data CSV to write.")
@click.option("--joint-columns", help="Comma-separated joint columns of the joint log in robot joint order, values in rad (m for prismatic joints); other columns are ignored.")
@click.option("--settle-s", type=float, default=0.5, show_default=True, help="Time skipped at the start of each still window, s.")
@click.option("--min-still-s", type=float, default=1.0, show_default=True, help="Shortest still window, s.")
@click.option("--max-gap-s", type=float, default=0.5, show_default=True, help="Longest gap between joint samples inside a still window, s.")
@click.option("--speed-span-s", type=float, default=0.1, show_default=True, help="Time span over which joint speed is measured, s.")
@_stillness_speed_options
@robot_option
@reports_input_errors
def still(
    joints_path: str, wrench_path: str, out_path: str, joint_columns: str | None, settle_s: float, min_still_s: float,
    max_gap_s: float, speed_span_s: float, max_speed_mm_s: float | None, max_speed_deg_s: float | None, min_samples: int, robot_name: str,
) -> None:
    """Cut a joint log and a wrench log (CSV, own clocks, one time base) into the recorded-data CSV: one configuration per still window.

    Stillness as bag2csv: every joint slower than --max-speed-mm-s / --max-speed-deg-s
    for at least --min-still-s; the thresholds are written in the `# stillness:` comment.
    """
    from wrenchcal.recording import write_recording
    from wrenchcal.timeseries import logs_to_recording

    robot = get_robot(robot_name)
    columns = None if joint_columns is None else tuple(name.strip() for name in joint_columns.split(","))
    settings = _stillness_settings(
        min_still_s=min_still_s, settle_s=settle_s, max_gap_s=max_gap_s, speed_span_s=speed_span_s, min_samples=min_samples,
        max_joint_speed=_still_speeds(max_speed_mm_s, max_speed_deg_s),
    )
    recording = logs_to_recording(joints_path, wrench_path, robot, joint_columns=columns, settings=settings)
    write_recording(out_path, recording, robot, comments=[f"robot: {robot.name}", f"from logs {Path(joints_path).name}, {Path(wrench_path).name}"])
    left_out = sum(c.startswith("left out: still window") for c in recording.comments)
    report_written(
        f"wrote {out_path}: {len(recording.config_ids)} still windows, {len(recording.sample_config)} wrench samples"
        + (f" ({left_out} window(s) with fewer than {settings.min_samples} wrench samples left out)" if left_out else ""),
    )


@main.command()
@click.option("--out", "out_dir", default="wrenchcal-report", show_default=True, type=click.Path(file_okay=False), help="Output folder, replaced as a whole: new, empty, or an earlier reproduce's output unchanged (its .wrenchcal-folder.json lists it); any other is refused.")
@seed_option
@click.option("--quick", is_flag=True, help="A small, fast version of the study (MedRUE: 4,000-configuration pool, 3 Monte Carlo robots; an arm: 4,000 configurations, 5 robots).")
@click.option("--monte-carlo", "monte_carlo", type=click.IntRange(min=0), default=None, help="Simulated robots K of the Monte Carlo (MedRUE: default 20, 3 with --quick; an arm: default 20, 5 with --quick, at least 1).")
@click.option("--bound-sigmas", type=click.FloatRange(min=0, min_open=True, max=1e6), default=3.0, show_default=True, help="MedRUE study only: how many σ the paper's ±1 N / ±0.2 N·m noise bounds are.")
@click.option("--samples", type=click.IntRange(min=1), default=None, help="Readings per calibration configuration (default 100 for the MedRUE, 30 for an arm).")
@click.option("--weighted", is_flag=True, help="MedRUE study only: weight residuals by 1/σ of each axis (the paper mixes N and N·m unweighted).")
@click.option("--method", type=click.Choice(["gauss-newton", "scipy"]), default="gauss-newton", show_default=True, help="MedRUE study only: identification solver.")
@click.option("--errors-on", type=click.Choice(["identifiable", "all"]), default="identifiable", show_default=True, help="MedRUE study only: parameters that get errors in the simulated robot of the headline study.")
@click.option("--poses", type=click.IntRange(min=1), default=None, help="Arm study only: calibration poses chosen by DETMAX (default 60).")
@click.option("--pool-size", "pool_size", type=click.IntRange(min=2), default=None, help="Arm study only: configurations of Ω (default 40,000; 4,000 with --quick).")
@click.option(
    "--index", "task_indices", multiple=True, type=click.Choice(TASK_INDEX_CHOICES),
    help="Task index compared with the study's observability indices on the same robots and noise (paired; repeat for both on an arm): "
    "I (TCP position) or I_orient (TCP orientation, serial arms). Default: I for the MedRUE, I_orient for an arm (--index I_orient --index I: both).",
)
@click.option("--target", "target_path", type=click.Path(dir_okay=False), help="The task index's target configurations (joint CSV; default: the study's target workspace Ω_t, where its errors are reported).")
@robot_option
@workers_option
@scheduler_option
@reports_input_errors
@click.pass_context
def reproduce(
    ctx: click.Context,
    out_dir: str = "wrenchcal-report",
    seed: int = 0,
    quick: bool = False,
    monte_carlo: int | None = None,
    bound_sigmas: float = 3.0,
    samples: int | None = None,
    weighted: bool = False,
    method: Literal["gauss-newton", "scipy"] = "gauss-newton",  # click.Choice
    errors_on: Literal["identifiable", "all"] = "identifiable",  # click.Choice
    poses: int | None = None,
    pool_size: int | None = None,
    task_indices: tuple[str, ...] = (),
    target_path: str | None = None,
    robot_name: str = "medrue",
    workers: int = 1,
    scheduler: str | None = None,
) -> None:
    """Run the simulation study and write the report to --out.

    With the default --robot medrue: the paper's study (MedRUE), O1–O5 and the
    task index I compared. With a serial arm (--robot ur5e, panda or a robot
    file): the arm study (docs/arm_study.md), O1 against I_orient (and I).
    The Monte Carlo runs on --workers processes or a Dask --scheduler; the files
    are the same, byte for byte, whatever runs it.
    """
    from dataclasses import replace

    from wrenchcal.executor import check_executor

    check_executor(workers, scheduler)

    given = {name for name in ctx.params if ctx.get_parameter_source(name) not in (click.core.ParameterSource.DEFAULT, None)}
    only_medrue = [f"--{name.replace('_', '-')}" for name in ("bound_sigmas", "weighted", "method", "errors_on") if name in given]
    if robot_name != "medrue":
        if only_medrue:
            fail(f"{', '.join(only_medrue)}: only for the MedRUE study (reproduce --robot medrue), not for --robot {robot_name}")
        _reproduce_arm(robot_name, out_dir, seed, quick, monte_carlo, samples, poses, pool_size, given, workers, scheduler, task_indices, target_path)
        return
    only_arm = [f"--{name.replace('_', '-')}" for name in ("poses", "pool_size") if name in given]
    if only_arm:
        fail(f"{', '.join(only_arm)}: only for the arm study (reproduce --robot ur5e, panda or a robot file), not for the MedRUE")
    samples = 100 if samples is None else samples
    from wrenchcal.design import INDEX_I, INDEX_I_ORIENT

    if INDEX_I_ORIENT in task_indices:
        fail(f"--index {INDEX_I_ORIENT} is for serial arms (reproduce --robot ur5e, panda or a robot file): the MedRUE study compares --index I")

    from wrenchcal.identify import IdentifySettings
    from wrenchcal.report.study_report import write_study
    from wrenchcal.robots import MedRUE
    from wrenchcal.study import QUICK, StudySettings, run_study

    medrue = MedRUE()
    target_q = _read_targets(medrue, INDEX_I, target_path)
    settings = QUICK if quick else StudySettings()
    settings = replace(
        settings,
        seed=seed,
        monte_carlo=settings.monte_carlo if monte_carlo is None else monte_carlo,
        noise=replace(settings.noise, bound_sigmas=bound_sigmas, samples=samples),
        weighted=weighted,
        identify=IdentifySettings(method=method),
        errors=replace(settings.errors, which=errors_on),
    )
    start = time.perf_counter()

    def on_stage(name: str) -> None:
        click.echo(f"[{time.perf_counter() - start:7.1f} s] {name}", err=True)

    study = run_study(
        medrue, settings, on_stage, _Progress(), workers=workers, scheduler=scheduler,
        task_target_q=target_q, task_target_source="omega_t" if target_path is None else Path(target_path).name,
    )
    on_stage("writing report")
    with staged_folder(out_dir, "reproduce") as staging:  # a complete report replaces the folder at the end, or nothing does
        results = write_study(study, staging)
    _print_task_index(results["task_index"])
    click.echo("stage times (s):", err=True)
    for name, seconds in study.times.seconds.items():
        click.echo(f"    {name:28s} {seconds:8.2f}", err=True)
    report_written(f"total {time.perf_counter() - start:.1f} s; report in {Path(out_dir) / 'report.html'}")


def _print_arm_indices(by_index: dict) -> None:
    """The arm study's line per task index: predicted (Cramér–Rao) and achieved TCP orientation RMS against O1, and the paired test."""
    indices = by_index["indices"]
    tests = {t["group_b"]: t for t in by_index.get("paired_t_tests_orientation", {}).get("tests", [])}
    head = indices["O1"]
    for name, v in indices.items():
        if name == "O1":
            continue
        t = tests.get(name)
        click.echo(
            f"index {name} vs O1: TCP orientation RMS predicted {v['predicted_orientation_rms_crb_deg']:.4f}° vs {head['predicted_orientation_rms_crb_deg']:.4f}°, "
            f"achieved {v['orientation_rms_mean_deg']:.4f}° vs {head['orientation_rms_mean_deg']:.4f}°"
            + ("" if t is None else f", paired t = {t['t_stat']:.2f}, p = {t['pvalue']:.3g}"),
            err=True,
        )


def _print_task_index(task: dict | None) -> None:
    """The MedRUE study's line on index I against the headline index: predicted and achieved Ω_t RMS, the paired test."""
    if task is None:
        return
    head, name = task["compared_with"], task["index"]
    crb = task["predicted_target_rms_crb_mm"]
    line = f"index {name} vs {head}: predicted Ω_t RMS (CRB) {crb[name]:.3f} vs {crb[head]:.3f} mm ({task['predicted_ratio_crb']:.2f}x lower)"
    achieved = task.get("achieved_target_rms_mean_mm")
    if achieved is not None:
        line += f"; achieved, mean over robots, {achieved[name]:.3f} vs {achieved[head]:.3f} mm"
    test = task.get("paired_t_test")
    if test is not None:
        line += f", paired t = {test['t_stat']:.2f}, p = {test['pvalue']:.3g}" + (" (significant)" if task["planned_comparison_significant"] else " (not significant)")
    click.echo(line, err=True)


def _reproduce_arm(
    robot_name: str, out_dir: str, seed: int, quick: bool, monte_carlo: int | None, samples: int | None, poses: int | None, pool_size: int | None, given: set[str],
    workers: int = 1, scheduler: str | None = None, task_indices: tuple[str, ...] = (), target_path: str | None = None,
) -> None:
    """``reproduce --robot ARM``: the arm study (:mod:`wrenchcal.arm_study`), written by :mod:`wrenchcal.report.arm_report`."""
    from dataclasses import replace

    from wrenchcal.arm_study import ARM_QUICK, ArmStudySettings, run_arm_study
    from wrenchcal.report.arm_report import write_arm_study
    from wrenchcal.robots import GravityRobot

    robot = get_robot(robot_name)
    if not isinstance(robot, GravityRobot) or robot.core.layout.world_frame or robot.core.layout.tool_frame:
        fail(f"--robot {robot_name}: the arm study needs a serial arm")
    if monte_carlo == 0:
        fail("--monte-carlo: the arm study needs at least 1 robot")
    settings = ARM_QUICK if quick else ArmStudySettings()
    changes: dict = {"seed": seed}
    if monte_carlo is not None:
        changes["robots"] = monte_carlo
    if samples is not None:
        changes["samples"] = samples
    if poses is not None:
        changes["n_poses"] = poses
    if pool_size is not None:
        changes["pool_size"] = pool_size
    if task_indices:
        changes["task_indices"] = tuple(dict.fromkeys(task_indices))  # a repeated --index counts once
    try:
        settings = replace(settings, **changes)
    except ValueError as exc:
        fail(str(exc))
    command = " ".join(
        ["wrenchcal reproduce", f"--robot {robot_name}"] + (["--quick"] if quick else []) + [f"--seed {seed}"]
        + [f"--{opt} {value}" for opt, key, value in (("monte-carlo", "monte_carlo", monte_carlo), ("samples", "samples", samples), ("poses", "poses", poses), ("pool-size", "pool_size", pool_size))
           if key in given]
        + [f"--index {name}" for name in settings.task_indices if task_indices]
        + ([f"--target {Path(target_path).name}"] if target_path is not None else [])
    )
    target_q = _read_targets(robot, settings.task_indices[0] if settings.task_indices else "I", target_path)
    start = time.perf_counter()

    def on_stage(name: str) -> None:
        click.echo(f"[{time.perf_counter() - start:7.1f} s] {name}", err=True)

    study = run_arm_study(
        robot, settings, on_stage, _Progress(), workers=workers, scheduler=scheduler,
        task_target_q=target_q, task_target_source="omega_t" if target_path is None else Path(target_path).name,
    )
    on_stage("writing report")
    with staged_folder(out_dir, "reproduce") as staging:  # a complete report replaces the folder at the end, or nothing does
        results = write_arm_study(study, staging, command, robot_name)
    ident = results["identifiability"]
    independent = ident["independent_study"]
    click.echo(
        f"rank {ident['rank_text']}" + ("" if independent is None else f" (independent study: {independent['rank']} of {independent['parameters']}, {'agree' if independent['agrees'] else 'differ'})"),
        err=True,
    )
    mc = results["monte_carlo"]
    _print_arm_table(mc)
    _print_arm_indices(results["by_index"])
    click.echo(
        f"TCP orientation {mc['orientation_deg']['before']['mean']:.4f}° -> {mc['orientation_deg']['after']['mean']:.4f}° "
        f"(floor {mc['orientation_deg']['floor']['mean']:.4f}°); position {mc['position_mm']['before']['mean']:.3f} -> "
        f"{mc['position_mm']['after']['mean']:.3f} mm (floor {mc['position_mm']['floor']['mean']:.3f} mm); worse in position: "
        f"{100 * mc['share_worse']['position']:.0f} % of {mc['robots']} robots",
        err=True,
    )
    click.echo("stage times (s):", err=True)
    for name, seconds in study.times.seconds.items():
        click.echo(f"    {name:28s} {seconds:8.2f}", err=True)
    report_written(f"total {time.perf_counter() - start:.1f} s; report in {Path(out_dir) / 'report.html'}")


def _split_list(option: str, text: str) -> list[str]:
    """The comma-separated items of an option's value (an empty item is refused)."""
    items = [item.strip() for item in text.split(",")]
    if not text.strip() or all(not item for item in items):
        fail(f"{option}: empty list (give comma-separated values, e.g. {option} 20,40,60)")
    if any(not item for item in items):
        fail(f"{option}: empty item in {text!r}")
    return items


def _int_list(option: str, text: str) -> tuple[int, ...]:
    """Comma-separated integers ``>= 1`` (ASCII digits)."""
    values = []
    for item in _split_list(option, text):
        if not (item.isascii() and item.isdigit()) or int(item) < 1:
            fail(f"{option}: {item!r} is not an integer >= 1")
        values.append(int(item))
    return tuple(values)


def _float_list(option: str, text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers ``> 0`` (ASCII decimals)."""
    from wrenchcal.io import parse_number

    values = []
    for item in _split_list(option, text):
        try:
            value = parse_number(item)
        except ValueError:
            fail(f"{option}: {item!r} is not a number")
        if not (math.isfinite(value) and value > 0):
            fail(f"{option}: {item!r} is not a finite factor > 0 (1.0 = simulate-recording's sensor noise)")
        values.append(value)
    return tuple(values)


@main.command()
@click.option("--n", "n_list", required=True, metavar="N1,N2,…", help="Calibration configurations per plan, comma-separated (e.g. 20,40,60).")
@click.option("--index", "index_list", default="O1", show_default=True, metavar="I1,I2,…", help="Indices, comma-separated (those `wrenchcal.design` supports: O1–O5, and the task indices I and I_orient, planned per samples and noise).")
@click.option("--samples", "samples_list", default="50", show_default=True, metavar="S1,S2,…", help="Samples per configuration, comma-separated.")
@click.option("--noise", "noise_list", default="1.0", show_default=True, metavar="F1,F2,…", help="Factors on simulate-recording's sensor noise σ, comma-separated (1.0 = that noise: the ATI Mini40 accuracy as 3σ).")
@click.option("--monte-carlo", "monte_carlo", type=click.IntRange(min=1), default=20, show_default=True, help="Simulated robots K per cell.")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False), help="Output folder: sweep.csv and sweep.png, replaced as a whole: new, empty, or an earlier sweep's output unchanged (its .wrenchcal-folder.json lists it); any other is refused.")
@robot_option
@pool_size_option
@seed_option
@workers_option
@scheduler_option
def sweep(
    n_list: str, index_list: str, samples_list: str, noise_list: str, monte_carlo: int, out_dir: str,
    robot_name: str, pool_size: int | None, seed: int, workers: int, scheduler: str | None,
) -> None:
    """Design study before a recording session: predicted and achieved accuracy over a grid of plans (docs/sweep.md).

    For every cell (n × index × samples × noise) and each of K simulated robots:
    the plan `wrenchcal plan` makes, a recording `simulate-recording` would
    simulate (noise scaled by the factor), `wrenchcal calibrate`, and the TCP
    errors over the target workspace — predicted by the calibration, achieved
    against the simulated truth, and the drawing's before calibration. Writes
    OUT/sweep.csv (one row per cell and robot) and OUT/sweep.png. The files are the
    same, byte for byte, whatever --workers or --scheduler.
    """
    from wrenchcal.executor import check_executor
    from wrenchcal.report.sweep_report import write_sweep
    from wrenchcal.sweep import SweepGrid, run_sweep

    indices = tuple(_split_list("--index", index_list))
    grid = SweepGrid(
        n=_int_list("--n", n_list), indices=indices, samples=_int_list("--samples", samples_list), noise=_float_list("--noise", noise_list),
        robots=monte_carlo, pool_size=pool_size, seed=seed,
    )
    check_executor(workers, scheduler)
    robot = get_robot(robot_name)
    if not isinstance(robot, GravityRobot):
        fail(f"--robot {robot_name}: the sweep needs a robot with a workspace sampler and joint speeds")
    start = time.perf_counter()
    result = run_sweep(robot, grid, workers=workers, scheduler=scheduler, log=lambda line: click.echo(line, err=True), on_progress=_Progress())
    with staged_folder(out_dir, "sweep") as staging:  # a complete sweep replaces the folder at the end, or nothing does
        write_sweep(result, staging)
    report_written(f"{result.message}; {time.perf_counter() - start:.1f} s; wrote {Path(out_dir) / 'sweep.csv'} and sweep.png")
