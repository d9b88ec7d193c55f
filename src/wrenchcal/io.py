"""Files: joint and result CSVs, parameter JSON. The only module besides the CLI that touches disk.

Conventions (DESIGN.md "Conventions"):

* CSV files have one header row of unit-suffixed column names (``q1_mm``,
  ``q2_deg``, ``x_mm``, ``Fx_N``, ``Tx_Nm``, ...); lines starting with ``#``
  before the header are comments. Numbers are written with Python's shortest
  round-trip representation, so reading a file back gives the same floats.
* A reader rejects a file with unknown or missing columns, an empty file, or a
  cell that is not a finite number, with a one-line :class:`InputError` naming
  the column (and row).
* Parameter files are JSON objects ``{"format": "wrenchcal-parameters/1",
  "robot": "medrue", "parameters": {"A1y_mm": -233.0, ...}}`` with every key
  of the robot's registry in file units (mm, deg, kg); optional
  ``"standard_errors"`` (same keys) and ``"description"``. A bare mapping of the
  parameter keys is accepted too. Files written by ``wrenchcal calibrate`` add
  ``"sensor_bias"`` (``{"Fx_N": …, "Tz_Nm": …}``, the F/T sensor's offsets),
  ``"sensor_bias_standard_errors"``, ``"intervals_95"`` (``{key: [low, high]}``)
  and ``"calibration"`` (how the fit went); :func:`read_sensor_bias` reads the bias.
* Every writer writes to a temporary file beside the target and renames it into
  place, so a failed command never leaves a partial file.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from wrenchcal.params import ParameterSpec

Array = NDArray[np.float64]

PARAMETER_FORMAT = "wrenchcal-parameters/1"
_PARAMETER_FILE_KEYS = {
    "format", "robot", "description", "parameters", "standard_errors",
    "sensor_bias", "sensor_bias_standard_errors", "intervals_95", "calibration",
}


class InputError(ValueError):
    """A file or argument that wrenchcal cannot use; the message is one line for the user."""


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[io.TextIOBase]:
    """Open a temporary file beside ``path``; rename it to ``path`` only on success."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(handle, mode, encoding=None if "b" in mode else "utf-8", newline=None if "b" in mode else "") as stream:
            yield stream
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def format_number(value: float) -> str:
    """Shortest round-trip text of a float (``nan`` and ``inf`` are refused)."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot write non-finite value {value!r}")
    return repr(value)


# -- CSV -----------------------------------------------------------------------
def read_table(
    path: str | os.PathLike[str],
    required: Sequence[str],
    optional: Sequence[str] = (),
    text_columns: Sequence[str] = (),
) -> tuple[dict[str, Array], dict[str, list[str]], list[str]]:
    """Read a CSV with exactly the ``required`` columns, plus any of ``optional``.

    Parameters
    ----------
    path : path
    required : sequence of str
        Columns that must be present.
    optional : sequence of str
        Columns that may be present.
    text_columns : sequence of str
        Columns (among required/optional) kept as text, not parsed as numbers.

    Returns
    -------
    numbers : dict of str to ndarray, shape (N,)
        Numeric columns in file units.
    texts : dict of str to list of str
        Text columns.
    comments : list of str
        Comment lines before the header, without the leading ``#``.

    Raises
    ------
    InputError
        Missing file, empty file, no data rows, unknown or missing columns, a
        ragged row, or a cell that is not a finite number.
    """
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8-sig", newline="") as stream:  # -sig: a spreadsheet's byte-order mark is not a column name
            text = stream.read()
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{name}: cannot read: {exc}") from None
    lines = text.splitlines()
    comments = []
    start = 0
    while start < len(lines) and (lines[start].startswith("#") or not lines[start].strip()):
        if lines[start].startswith("#"):
            comments.append(lines[start][1:].strip())
        start += 1
    rows, row_lines = [], []  # row_lines: the file line where each row ends (1-based)
    reader = csv.reader(lines[start:])
    try:
        for row in reader:
            rows.append(row)
            row_lines.append(start + reader.line_num)
    except csv.Error as exc:
        raise InputError(f"{name}: not a readable CSV: {exc}") from None
    if not rows:
        raise InputError(f"{name}: empty file (expected a header with columns {', '.join(required)})")
    header = [column.strip() for column in rows[0]]
    known = set(required) | set(optional)
    unknown = [column for column in header if column not in known]
    if unknown:
        raise InputError(f"{name}: unknown column(s): {', '.join(unknown)} (expected {', '.join(required)})")
    missing = [column for column in required if column not in header]
    if missing:
        raise InputError(f"{name}: missing column(s): {', '.join(missing)}")
    duplicated = sorted({column for column in header if header.count(column) > 1})
    if duplicated:
        raise InputError(f"{name}: duplicated column(s): {', '.join(duplicated)}")
    kept = [(row, line) for row, line in zip(rows[1:], row_lines[1:]) if any(cell.strip() for cell in row)]
    data = [row for row, _ in kept]
    if not data:
        raise InputError(f"{name}: no data rows")
    numbers: dict[str, Array] = {}
    texts: dict[str, list[str]] = {}
    for col, column in enumerate(header):
        if column in text_columns:
            texts[column] = []
        else:
            numbers[column] = np.empty(len(data))
    for r, (row, line) in enumerate(kept):
        if len(row) != len(header):
            raise InputError(f"{name}: line {line}: {len(row)} cells, expected {len(header)}")
        for column, cell in zip(header, row):
            if column in texts:
                texts[column].append(cell.strip())
                continue
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{name}: line {line}: column {column}: not a number: {cell.strip()!r}") from None
            if not math.isfinite(value):
                raise InputError(f"{name}: line {line}: column {column}: not a finite number: {cell.strip()!r}")
            numbers[column][r] = value
    return numbers, texts, comments


def write_table(
    path: str | os.PathLike[str],
    columns: Mapping[str, Sequence[object] | Array],
    comments: Sequence[str] = (),
) -> None:
    """Write columns to a CSV atomically.

    Floats use the shortest round-trip text; bools are written ``true``/``false``;
    other values with ``str``. ``comments`` become ``# ...`` lines before the header.
    """
    names = list(columns)
    lengths = {len(columns[name]) for name in names}
    if len(lengths) > 1:
        raise ValueError(f"columns differ in length: {sorted(lengths)}")
    cells = []
    for name in names:
        values = columns[name]
        if isinstance(values, np.ndarray) and values.dtype.kind == "f":
            cells.append([format_number(v) for v in values.tolist()])
        elif isinstance(values, np.ndarray) and values.dtype.kind == "b":
            cells.append(["true" if v else "false" for v in values.tolist()])
        else:
            cells.append([("true" if v else "false") if isinstance(v, (bool, np.bool_)) else (format_number(v) if isinstance(v, float) else str(v)) for v in values])
    with atomic_write(path) as stream:
        for comment in comments:
            stream.write(f"# {comment}\n")
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(names)
        writer.writerows(zip(*cells))


def read_joints(path: str | os.PathLike[str], columns: Sequence[str], to_si: Array, optional: Sequence[str] = ()) -> tuple[Array, dict[str, Array]]:
    """Read a joint CSV (columns as ``forward``).

    Returns
    -------
    q : ndarray, shape (N, n_joints)
        Joints, SI (m, rad).
    numbers : dict of str to ndarray, shape (N,)
        Every numeric column as read, file units (joints included, so that they
        can be written back exactly).
    """
    numbers, _, _ = read_table(path, columns, optional)
    q = np.column_stack([numbers[c] for c in columns]) * to_si
    return q, numbers


# -- parameter JSON ------------------------------------------------------------
def read_parameters(path: str | os.PathLike[str], spec: ParameterSpec, robot: str) -> Array:
    """Read a parameter file (see module docstring) into an SI vector ``(P,)``.

    Raises
    ------
    InputError
        Unreadable JSON, another robot's file, unknown, missing or non-finite keys.
    """
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as stream:
            data = json.load(stream)
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{name}: not a JSON parameter file: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"{name}: expected a JSON object of parameters")
    if "parameters" in data:
        unknown = sorted(set(data) - _PARAMETER_FILE_KEYS)
        if unknown:
            raise InputError(f"{name}: unknown top-level key(s): {', '.join(unknown)}")
        if data.get("robot", robot) != robot:
            raise InputError(f"{name}: parameters of robot {data['robot']!r}, expected {robot!r}")
        values = data["parameters"]
        if not isinstance(values, dict):
            raise InputError(f"{name}: 'parameters' must be an object")
    else:
        values = data
    try:
        return spec.from_file_units(values, source=name)
    except ValueError as exc:
        raise InputError(str(exc)) from None


def read_sensor_bias(path: str | os.PathLike[str], columns: Sequence[str]) -> Array:
    """The ``"sensor_bias"`` of a parameter file, shape (6,), N and N·m; zeros when absent.

    Raises
    ------
    InputError
        Unreadable file, or a bias with unknown, missing or non-finite entries.
    """
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as stream:
            data = json.load(stream)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{name}: not a JSON parameter file: {exc}") from None
    bias = data.get("sensor_bias") if isinstance(data, dict) else None
    if bias is None:
        return np.zeros(len(columns))
    if not isinstance(bias, dict) or set(bias) != set(columns):
        raise InputError(f"{name}: sensor_bias must have exactly the keys {', '.join(columns)}")
    values = [bias[c] for c in columns]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
        raise InputError(f"{name}: sensor_bias values must be finite numbers")
    return np.array(values, dtype=float)


def write_parameters(
    path: str | os.PathLike[str],
    spec: ParameterSpec,
    robot: str,
    p: Array,
    standard_errors: Array | None = None,
    description: str = "",
    extra: Mapping[str, object] | None = None,
) -> None:
    """Write an SI parameter vector ``(P,)`` (and optional standard errors) as a parameter file.

    ``standard_errors`` (P,) lists only its finite entries: NaN marks a parameter
    held at its value (not identified), which has no standard error.

    ``extra`` adds top-level entries among the documented optional keys
    (``sensor_bias``, ``sensor_bias_standard_errors``, ``intervals_95``, ``calibration``).
    """
    document: dict[str, object] = {"format": PARAMETER_FORMAT, "robot": robot}
    if description:
        document["description"] = description
    document["parameters"] = spec.to_file_units(p)
    if standard_errors is not None:
        # only the parameters that have one (NaN marks those held fixed)
        finite = np.isfinite(standard_errors)
        document["standard_errors"] = {k: v for k, v, ok in zip(spec.file_keys, spec.to_file_units(np.where(finite, standard_errors, 0.0)).values(), finite) if ok}
    for key, value in (extra or {}).items():
        if key not in _PARAMETER_FILE_KEYS:
            raise ValueError(f"not a parameter-file key: {key!r}")
        document[key] = value
    write_json(path, document)


def write_json(path: str | os.PathLike[str], document: object) -> None:
    """Write JSON atomically, refusing NaN and infinity (use null)."""
    text = json.dumps(document, indent=2, allow_nan=False)
    with atomic_write(path) as stream:
        stream.write(text + "\n")
