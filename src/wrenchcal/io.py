"""Files: joint and result CSVs, parameter JSON. The only module besides the CLI that touches disk.

Conventions (README "Files"):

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
  place, so a failed command never leaves a partial file. Inside
  :func:`output_transaction` (every CLI command runs in one) the renames wait
  until the command succeeds: a failed command leaves no new file at all. A
  symlink given as a target is written through (its target file is replaced,
  the link stays); new files get the permissions the umask allows (0666 & ~umask),
  a replaced file keeps its permissions.
* Inputs are read whole, bounded: a file must be a regular file of at most
  :data:`MAX_INPUT_BYTES` (256 MiB); a device, pipe or folder is refused. Numbers
  are ASCII decimal (``1_2`` and full-width digits are not numbers); JSON with a
  repeated key or nesting deeper than Python's recursion limit is refused; JSON
  integers of more than 18 digits are read as floats (so ``1e400`` and a
  400-digit integer both become infinite and are refused as non-finite).
* :func:`check_paths` refuses, before any work, an output that is a folder, lies
  in a folder that cannot be written, or is the same file (after symlinks, ``..``
  and hard links) as an input or another output; and an output folder that is
  not new, empty or the same command's earlier output unchanged
  (:func:`replace_refusal`, from the folder's :data:`FOLDER_MANIFEST`), checked
  again when the folder is put in place.
"""

from __future__ import annotations

import contextlib
import contextvars
import csv
import json
import math
import os
import re
import shutil
import stat
import sys
import tempfile
from pathlib import Path
from typing import IO, Any, Callable, Iterator, Mapping, NamedTuple, Sequence, overload

import numpy as np
from numpy.typing import NDArray

from wrenchcal.checks import MAX_WRENCH, check_finite_number, check_wrench_values
from wrenchcal.errors import InputError, format_items
from wrenchcal.params import ParameterSpec

Array = NDArray[np.float64]

PARAMETER_FORMAT = "wrenchcal-parameters/1"
_PARAMETER_FILE_KEYS = {
    "format", "robot", "description", "parameters", "standard_errors",
    "sensor_bias", "sensor_bias_standard_errors", "intervals_95", "calibration",
}


# InputError lives in wrenchcal.errors; ``from wrenchcal.io import InputError`` keeps working.

#: Largest input file wrenchcal reads, bytes (256 MiB): a CSV of about two million
#: samples. Larger files, and files that are not regular files (devices such as
#: ``/dev/zero``, pipes), are refused with one line.
MAX_INPUT_BYTES = 256 * 2**20


# -- outputs: temporaries committed at the end ---------------------------------------
class OutputTransaction:
    """Outputs written so far by one command: temporaries waiting to be renamed into place.

    :meth:`commit` renames every pending file (then every staged folder) into
    place; :meth:`rollback` removes them and the folders made for them. Nothing
    the command meant to write is visible before :meth:`commit`.
    """

    def __init__(self) -> None:
        self.files: list[tuple[str, str]] = []  # (temporary, target)
        self.folders: list[tuple[str, str, str]] = []  # (temporary folder, target folder, command that wrote it)
        self.made: list[str] = []  # parent folders created for outputs, outermost first
        self.after: list[Callable[[], None]] = []  # run once the outputs are in place (:func:`after_commit`)

    def commit(self) -> None:
        """Put every output in place; Ctrl-C and SIGTERM wait until it is done (no half-committed outputs)."""
        with _signals_held():
            for tmp, target in self.files:
                _put_in_place(tmp, target)
            self.files.clear()
            for tmp, target, command in self.folders:
                _put_folder_in_place(tmp, target, command)
            self.folders.clear()
            self.made.clear()

    def rollback(self) -> None:
        for tmp, _ in self.files:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for tmp, _, _ in self.folders:
            shutil.rmtree(tmp, ignore_errors=True)
        for folder in reversed(self.made):
            with contextlib.suppress(OSError):
                os.rmdir(folder)  # only if still empty
        self.files.clear()
        self.folders.clear()
        self.made.clear()
        self.after.clear()

    def finish(self) -> None:
        """Run the actions held for after the commit (:func:`after_commit`), in the order given."""
        actions, self.after = self.after, []
        for action in actions:
            action()


_TRANSACTION: contextvars.ContextVar[OutputTransaction | None] = contextvars.ContextVar("wrenchcal_output_transaction", default=None)


@contextlib.contextmanager
def output_transaction() -> Iterator[OutputTransaction]:
    """Hold every :func:`atomic_write` and :func:`staged_folder` until the block ends without an exception.

    On success the outputs are renamed into place; on any exception (Ctrl-C
    included) the temporaries are removed and no output appears, except for an
    exception with ``keeps_outputs`` (:class:`~wrenchcal.errors.VerdictError`:
    the command finished, and its files say what the verdict is). Nested blocks
    join the outer one.
    """
    current = _TRANSACTION.get()
    if current is not None:
        yield current
        return
    transaction = OutputTransaction()
    token = _TRANSACTION.set(transaction)
    try:
        yield transaction
    except BaseException as exc:
        if getattr(exc, "keeps_outputs", False):  # a verdict: the outputs are complete, and marked
            try:
                transaction.commit()
            except OSError:
                transaction.rollback()
                raise exc from None
            transaction.finish()
        else:
            transaction.rollback()
        raise
    else:
        try:
            transaction.commit()
        except OSError as exc:
            transaction.rollback()
            raise InputError(f"cannot put the outputs in place: {_os_reason(exc)}") from None
        transaction.finish()
    finally:
        _TRANSACTION.reset(token)


def after_commit(action: Callable[[], None]) -> None:
    """Run ``action`` once the outputs are in place: at the end of the current :func:`output_transaction`, or now outside one.

    Held actions are dropped on a rollback: nothing that should follow the
    outputs (a success line, removing the files an earlier run left beside
    them) happens when they did not appear.
    """
    current = _TRANSACTION.get()
    if current is None:
        action()
    else:
        current.after.append(action)


def report_written(message: str) -> None:
    """Print ``message`` (a success line: what was written) on stderr once the outputs are in place (:func:`after_commit`)."""

    def write() -> None:
        sys.stderr.write(message + "\n")
        sys.stderr.flush()

    after_commit(write)


def _os_reason(exc: OSError) -> str:
    """The short reason of an OS error, with the file it names."""
    where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
    return f"{where}{exc.strerror or type(exc).__name__}"


def is_special_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` exists and is neither a regular file nor a folder: a device (``/dev/null``, a terminal), a pipe or a socket."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def _put_in_place(tmp: str, target: str) -> None:
    """Rename the finished temporary ``tmp`` to ``target``; into a device or pipe, copy its bytes through instead.

    Renaming over ``/dev/null`` or a named pipe would replace it with a regular
    file; writing through is what ``--json /dev/stdout`` or ``--out /dev/null``
    mean.
    """
    if not is_special_file(target):
        os.replace(tmp, target)
        return
    try:
        with open(tmp, "rb") as source, open(target, "wb") as sink:
            shutil.copyfileobj(source, sink)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, target) from None
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def file_mode(target: str | os.PathLike[str]) -> int:
    """Permissions for a new output at ``target``: those of the file it replaces, else 0666 & ~umask."""
    with contextlib.suppress(OSError):
        return stat.S_IMODE(os.stat(target).st_mode)
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _make_parents(folder: Path, transaction: OutputTransaction | None) -> None:
    """Create ``folder`` and missing parents, remembering them so that a rollback can remove them."""
    missing = []
    here = folder
    while not here.exists() and here != here.parent:
        missing.append(here)
        here = here.parent
    for made in reversed(missing):
        try:
            made.mkdir()
        except FileExistsError:
            if not made.is_dir():
                raise InputError(f"{made}: exists and is not a folder") from None
            continue
        except OSError as exc:
            raise InputError(f"{made}: cannot create the folder: {exc.strerror}") from None
        if transaction is not None:
            transaction.made.append(os.fspath(made))


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it to ``path`` only on success.

    A symlink at ``path`` is written through: its target is replaced and the link
    kept. A device or pipe at ``path`` (``/dev/null``, ``/dev/stdout``, a named
    pipe) is written through too, at the same moment, instead of being replaced
    by a regular file (:func:`is_special_file`); its temporary lives in the
    system's temporary folder. Inside :func:`output_transaction` the rename
    waits for the end of the transaction. OS errors (a read-only folder,
    ``/proc``, a folder at ``path``) become one-line :class:`InputError`.
    """
    name = os.fspath(path)
    special = is_special_file(name)  # by name: /dev/stdout's link resolves to a pipe only the kernel can open
    target = Path(name if special else os.path.realpath(name))
    if target.is_dir():
        raise InputError(f"{name}: is a folder, expected a file to write")
    transaction = _TRANSACTION.get()
    if not special:
        _make_parents(target.parent, transaction)
    permissions = 0o600 if special else file_mode(target)
    try:
        handle, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=None if special else target.parent)
    except OSError as exc:
        raise InputError(f"{name}: cannot write: {exc.strerror}") from None
    try:
        os.fchmod(handle, permissions)
        with os.fdopen(handle, mode, encoding=None if "b" in mode else "utf-8", newline=None if "b" in mode else "") as stream:
            yield stream
        if transaction is None:
            try:
                _put_in_place(tmp, os.fspath(target))
            except OSError as exc:
                raise InputError(f"{name}: cannot write: {_os_reason(exc)}") from None
        else:
            transaction.files.append((tmp, os.fspath(target)))
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM wait: noted, then raised again at its end to their own handlers.

    Handlers can be set in the main thread only; elsewhere the block runs as it is.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = {number: signal.signal(number, lambda signum, frame: held.append(signum)) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)  # None: a handler not set from Python
        if held:
            signal.raise_signal(held[0])  # its handler runs now: Terminated or KeyboardInterrupt, after the outputs are in place


#: The file in every folder wrenchcal writes as a whole (``reproduce``'s and ``sweep``'s
#: ``--out``) that lists what it wrote: the only proof that replacing the folder loses
#: nothing of the user's.
FOLDER_MANIFEST = ".wrenchcal-folder.json"
FOLDER_FORMAT = "wrenchcal-folder/1"


def _folder_files(folder: str) -> dict[str, tuple[int, str]]:
    """Every entry under ``folder`` but the manifest: relative path -> (bytes, sha256).

    A folder is ``(0, "folder")``; a link, pipe or device ``(-1, "")``; a folder
    that cannot be listed ``(-1, "unreadable")``: none of these but folders is
    ever in a manifest, so such an entry keeps the folder from being replaced.
    """
    import hashlib

    found: dict[str, tuple[int, str]] = {}

    def unreadable(error: OSError) -> None:
        if error.filename is not None:
            found[os.path.relpath(error.filename, folder)] = (-1, "unreadable")

    for root, dirs, files in os.walk(folder, onerror=unreadable):
        for entry in sorted(dirs) + sorted(files):
            path = os.path.join(root, entry)
            relative = os.path.relpath(path, folder)
            if relative == FOLDER_MANIFEST:
                continue
            info = os.lstat(path)
            if stat.S_ISDIR(info.st_mode):
                found.setdefault(relative, (0, "folder"))
            elif not stat.S_ISREG(info.st_mode):
                found[relative] = (-1, "")  # a link, pipe or device: never wrenchcal's
            else:
                digest = hashlib.sha256()
                with open(path, "rb") as stream:
                    for block in iter(lambda: stream.read(1 << 20), b""):
                        digest.update(block)
                found[relative] = (info.st_size, digest.hexdigest())
    return dict(sorted(found.items()))


def write_folder_manifest(folder: str | os.PathLike[str], command: str) -> None:
    """Write :data:`FOLDER_MANIFEST` into a complete ``folder``: the command and every file's size and sha256.

    JSON ``{"format": "wrenchcal-folder/1", "command": "reproduce", "files":
    {"report.md": {"bytes": 1234, "sha256": "…"}, "figures": {"bytes": 0,
    "sha256": "folder"}, ...}}``, the same bytes for the same files (no times),
    read back by :func:`replace_refusal` before the folder is replaced.
    """
    files = {name: {"bytes": size, "sha256": digest} for name, (size, digest) in _folder_files(os.fspath(folder)).items()}
    with open(os.path.join(folder, FOLDER_MANIFEST), "w", encoding="utf-8") as stream:
        json.dump({"format": FOLDER_FORMAT, "command": command, "files": files}, stream, indent=1, sort_keys=True)
        stream.write("\n")


@contextlib.contextmanager
def staged_folder(path: str | os.PathLike[str], command: str = "wrenchcal") -> Iterator[Path]:
    """A new temporary folder beside ``path`` to fill; it replaces ``path`` as a whole on success.

    An older folder at ``path`` is renamed away, the new one renamed in, and the
    old one removed, so ``path`` always holds one complete run (or is untouched
    when the command fails). Inside :func:`output_transaction` the swap waits for
    the end of the transaction. Before the swap, :func:`write_folder_manifest`
    records what ``command`` wrote, so that a later run can tell whether the
    folder still holds only that.
    """
    name = os.fspath(path)
    target = Path(os.path.realpath(name))
    if target.exists() and not target.is_dir():
        raise InputError(f"{name}: exists and is not a folder")
    transaction = _TRANSACTION.get()
    _make_parents(target.parent, transaction)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    except OSError as exc:
        raise InputError(f"{name}: cannot write: {exc.strerror}") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        yield tmp
        if transaction is None:
            with _signals_held():
                _put_folder_in_place(os.fspath(tmp), os.fspath(target), command)
        else:
            transaction.folders.append((os.fspath(tmp), os.fspath(target), command))
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _put_folder_in_place(tmp: str, target: str, command: str) -> None:
    """Replace ``target`` by the complete ``tmp``, with its :data:`FOLDER_MANIFEST`, unless ``target`` changed during the run.

    A ``target`` that can no longer be replaced (a file saved into it meanwhile,
    :func:`replace_refusal`) is left as it was; the new folder is renamed to a
    visible ``<target>.new-…`` beside it and the error names it: nothing of
    ``target`` and nothing computed is lost.
    """
    write_folder_manifest(tmp, command)
    refusal = replace_refusal(target, command) if os.path.isdir(target) else None
    if refusal is None:
        _replace_folder(tmp, target)
        return
    kept = tempfile.mkdtemp(prefix=f"{os.path.basename(target)}.new-", dir=os.path.dirname(target))
    os.rmdir(kept)
    os.rename(tmp, kept)

    def shown(path: str) -> str:
        relative = os.path.relpath(path)
        return relative if len(relative) < len(path) else path

    raise InputError(f"{shown(target)}: changed during the run ({refusal.cause}): left as it was; the new output is in {shown(kept)}")


def _replace_folder(tmp: str, target: str) -> None:
    """Rename ``tmp`` to ``target``; an older ``target`` is renamed away first and removed after."""
    old = None
    if os.path.lexists(target):
        old = tempfile.mkdtemp(prefix=f".{os.path.basename(target)}.old.", dir=os.path.dirname(target))
        os.rmdir(old)
        os.rename(target, old)
    try:
        os.rename(tmp, target)
    except BaseException:
        if old is not None:
            os.rename(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _same_file(a: str, b: str) -> bool:
    """Whether two paths name one file: ``os.path.samefile`` where both exist, else equal real paths."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


def _inside(path: str, folder: str) -> bool:
    real, top = os.path.realpath(path), os.path.realpath(folder)
    return real == top or real.startswith(top.rstrip(os.sep) + os.sep)


#: Files by which a folder without a manifest is recognised as an earlier report (for the message only).
_EARLIER_REPORT_FILES: tuple[str, ...] = ("results.json", "sweep.csv")


def _shown(names: Sequence[str], most: int = 3) -> str:
    """Up to ``most`` file names for a message (:func:`~wrenchcal.errors.format_items`), each printable (``repr`` where a name holds a newline or such)."""
    return format_items((name if name.isprintable() else repr(name) for name in names), most)


def _read_manifest(folder: str) -> tuple[str, dict[str, tuple[int, str]]] | None:
    """The command and the listed entries of ``folder``'s :data:`FOLDER_MANIFEST`, or None when absent or not a valid one."""
    path = os.path.join(folder, FOLDER_MANIFEST)
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):  # a pipe would block, a link could point anywhere
            return None
        manifest = load_json(path, "wrenchcal folder list")
        if not isinstance(manifest, dict) or manifest.get("format") != FOLDER_FORMAT or not isinstance(manifest.get("command"), str):
            return None
        listed = {str(entry): (int(value["bytes"]), str(value["sha256"])) for entry, value in manifest["files"].items()}
    except (OSError, InputError, ValueError, TypeError, KeyError, AttributeError, OverflowError):
        return None
    return manifest["command"], listed


class Refusal(NamedTuple):
    """Why a folder may not be replaced: ``cause`` (what is in it) and ``rest`` (what replacing it would do, and what to do)."""

    cause: str
    rest: str

    def __str__(self) -> str:
        return self.cause + self.rest


def replace_refusal(folder: str | os.PathLike[str], command: str | None) -> Refusal | None:
    """Why ``folder`` may not be replaced as a whole, or None when it may: it is empty, or holds just what wrenchcal wrote.

    A folder may be replaced when it is empty, or when its :data:`FOLDER_MANIFEST`
    (written by ``command``, when given) lists every entry in it, each file with
    its size and sha256 unchanged. A file or folder added (even an empty one, or
    one that cannot be read), a file changed, another command's output, or no
    valid manifest: a :class:`Refusal`, whose text ends a one-line message.
    """
    folder = os.fspath(folder)
    if not os.listdir(folder):
        return None
    new_or_empty = "name a new or empty folder, or delete this one"
    present = _folder_files(folder)
    manifest = _read_manifest(folder)
    if manifest is None:
        if any(os.path.isfile(os.path.join(folder, marker)) for marker in _EARLIER_REPORT_FILES):
            return Refusal(
                f"holds a report without the list of its files ({FOLDER_MANIFEST}: written by an earlier wrenchcal, or damaged)",
                f", so it is not replaced ({_shown(sorted(present))}): name another folder, or delete this one if nothing in it is yours",
            )
        return Refusal(f"holds files wrenchcal did not write ({_shown(sorted(present))})", f" and would be replaced as a whole: {new_or_empty}")
    written_by, listed = manifest
    if command is not None and written_by != command:
        return Refusal(f"holds the output of wrenchcal {written_by}", f", which {command} would replace as a whole: name another folder")
    added = sorted(entry for entry in present if entry not in listed)
    if added:
        return Refusal(f"holds files wrenchcal did not write ({_shown(added)})", f" and would be replaced as a whole: {new_or_empty}")
    changed = sorted(entry for entry, value in present.items() if value != listed[entry])
    if changed:
        return Refusal(f"files changed since wrenchcal wrote them ({_shown(changed)})", f" would be replaced as a whole: {new_or_empty}")
    return None


def _check_replaceable(label: str, name: str, folder: str, command: str | None) -> None:
    """Refuse to replace ``folder`` as a whole: the current folder or one above it, or a :func:`replace_refusal`."""
    here = os.path.realpath(os.getcwd())
    if _inside(here, folder):
        raise InputError(f"{label} {name}: is the current folder or holds it, and would be replaced as a whole: name a folder of its own")
    reason = replace_refusal(folder, command)
    if reason is not None:
        raise InputError(f"{label} {name}: {reason}")


def _check_writable(label: str, name: str, folder: str) -> None:
    """Refuse when files cannot be created in ``folder`` or in the nearest existing folder above it."""
    here = os.path.abspath(folder)
    while not os.path.exists(here):
        parent = os.path.dirname(here)
        if parent == here:
            break
        here = parent
    if not os.path.isdir(here):
        raise InputError(f"{label} {name}: {here} is a file, not a folder")
    try:
        handle, probe = tempfile.mkstemp(prefix=".wrenchcal-probe.", dir=here)
    except OSError as exc:
        raise InputError(f"{label} {name}: cannot write in {here}: {exc.strerror}") from None
    os.close(handle)
    os.unlink(probe)


PathLabels = Mapping[str, "str | os.PathLike[str]"] | Sequence[tuple[str, "str | os.PathLike[str]"]]


def _labelled(paths: PathLabels | None) -> list[tuple[str, str]]:
    items = paths.items() if isinstance(paths, Mapping) else (paths or [])
    return [(label, os.fspath(path)) for label, path in items]


def check_paths(inputs: PathLabels, outputs: PathLabels, folders: PathLabels | None = None, command: str | None = None) -> None:
    """Refuse outputs that would destroy an input, collide, or cannot be written — before any work.

    Parameters
    ----------
    inputs, outputs, folders : mapping of label to path, or sequence of (label, path)
        Files read, files written (side files included) and folders written as a
        whole; the label (``"--out"``) names the path in messages.
    command : str, optional
        The command writing the folders (``"reproduce"``): an existing folder
        must be empty or hold only that command's earlier output, unchanged
        (:func:`_check_replaceable`).

    Raises
    ------
    InputError
        An output (or a file inside an output folder) is the same file as an
        input or another output, after symlinks, ``..`` and hard links; an
        output file is an existing folder, or an output folder an existing file;
        an output folder is the current one or holds files wrenchcal did not
        write there; or nothing can be created where an output goes.
    """
    sources = _labelled(inputs)
    seen: list[tuple[str, str]] = []
    for label, name, is_folder in [(k, v, False) for k, v in _labelled(outputs)] + [(k, v, True) for k, v in _labelled(folders)]:
        real = os.path.realpath(name)
        if is_folder and os.path.exists(real) and not os.path.isdir(real):
            raise InputError(f"{label} {name}: exists and is not a folder")
        if not is_folder and os.path.isdir(real):
            raise InputError(f"{label} {name}: is a folder, expected a file to write")
        for in_label, in_name in sources:
            if _same_file(name, in_name) or (is_folder and _inside(in_name, name)):
                what = "holds" if is_folder and not _same_file(name, in_name) else "is the same file as"
                raise InputError(f"{label} {name} {what} the input {in_label} {in_name}; refusing to overwrite an input")
        for other_label, other in seen:
            if _same_file(name, other) or (is_folder and _inside(other, name)):
                raise InputError(f"{label} {name} and {other_label} {other} are the same file; give each output its own path")
        if is_folder and os.path.isdir(real):
            _check_replaceable(label, name, real, command)
        seen.append((label, name))
        if not is_folder and is_special_file(name):
            continue  # a device or pipe is written through (atomic_write): nothing is created beside it
        _check_writable(label, name, os.path.dirname(real))  # a folder too: its new version is made beside it, then renamed


# -- inputs: bounded, strict -------------------------------------------------------
def column_names(columns: Sequence[str]) -> list[str]:
    """Column names for a message, an empty one shown as ``(an empty name: a trailing comma?)``."""
    return [column if column else "(an empty name: a trailing comma?)" for column in columns]


def read_bytes(path: str | os.PathLike[str], limit: int | None = None, name: str | None = None) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (default :data:`MAX_INPUT_BYTES`).

    ``name`` (default the path) starts every message.

    Raises
    ------
    InputError
        Missing file, a folder, a device or pipe, or a file over the limit.
    """
    path_name = os.fspath(path)
    name = path_name if name is None else name
    limit = MAX_INPUT_BYTES if limit is None else limit
    try:
        info = os.stat(path_name)
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except OSError as exc:
        raise InputError(f"{name}: cannot read: {exc.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputError(f"{name}: cannot read: is a folder, expected a file")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(f"{name}: cannot read: not a regular file (a device, pipe or socket)")
    if info.st_size > limit:
        raise InputError(f"{name}: {info.st_size} bytes is over wrenchcal's input limit of {limit} bytes ({limit / 2**20:g} MiB)")
    try:
        with open(path_name, "rb") as stream:
            data = stream.read(limit + 1)
    except OSError as exc:
        raise InputError(f"{name}: cannot read: {exc.strerror}") from None
    if len(data) > limit:
        raise InputError(f"{name}: over wrenchcal's input limit of {limit} bytes ({limit / 2**20:g} MiB)")
    return data


def read_text(path: str | os.PathLike[str], encoding: str = "utf-8", limit: int | None = None) -> str:
    """The text of a regular file of at most ``limit`` bytes (default :data:`MAX_INPUT_BYTES`).

    Line endings are kept as in the file (as ``open(..., newline="")``).

    Raises
    ------
    InputError
        Missing file, a folder, a device or pipe, a file over the limit, or
        bytes that are not ``encoding`` text.
    """
    name = os.fspath(path)
    data = read_bytes(path, limit)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise InputError(f"{name}: cannot read: {exc}") from None


#: A number cell: ASCII decimal with optional sign, point and exponent (or nan/inf, refused later as non-finite).
_NUMBER = re.compile(r"[+-]?(?:(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", re.ASCII | re.IGNORECASE)


def parse_number(text: str) -> float:
    """A CSV cell as a float: ASCII decimal only (``float`` also takes ``1_2`` and full-width digits; this does not).

    Raises
    ------
    ValueError
        If ``text`` (stripped) is not such a number.
    """
    cell = text.strip()
    if not _NUMBER.fullmatch(cell):
        raise ValueError(f"not a number: {cell!r}")
    return float(cell)


class _JSONRefused(Exception):
    """A JSON construct wrenchcal refuses (raised from the decoder hooks)."""


def _unique_keys(pairs: list[tuple[str, object]]) -> dict[str, object]:
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        repeated = sorted({k for k in keys if keys.count(k) > 1})
        raise _JSONRefused(f"repeated key(s) {format_items(repr(k) for k in repeated)} in one object")
    return dict(pairs)


def _parse_int(text: str) -> int | float:
    # past 18 digits an integer is read as a float: 1e308 and beyond become inf, refused as non-finite by the readers
    return int(text) if len(text) <= 18 else float(text)


def load_json(path: str | os.PathLike[str], what: str = "JSON file") -> object:
    """Parse a JSON file strictly: bounded size, no repeated keys, no stack overflow, huge integers as floats.

    Raises
    ------
    InputError
        Unreadable or oversized file, invalid JSON (the message says "not a ``what``").
    """
    name = os.fspath(path)
    text = read_text(name)
    try:
        return json.loads(text, object_pairs_hook=_unique_keys, parse_int=_parse_int)  # NaN/Infinity parse, and the readers refuse them naming the key
    except _JSONRefused as exc:
        raise InputError(f"{name}: not a {what}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{name}: not a {what}: {exc}") from None
    except RecursionError:
        raise InputError(f"{name}: not a {what}: nested too deeply") from None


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
    text = read_text(name, encoding="utf-8-sig")  # -sig: a spreadsheet's byte-order mark is not a column name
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
        raise InputError(f"{name}: unknown column(s): {', '.join(column_names(unknown))} (expected {', '.join(required)})")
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
                value = parse_number(cell)
            except ValueError:
                raise InputError(f"{name}: line {line}: column {column}: not a number: {cell.strip()!r}") from None
            if not math.isfinite(value):
                raise InputError(f"{name}: line {line}: column {column}: not a finite number: {cell.strip()!r}")
            numbers[column][r] = value
    return numbers, texts, comments


def write_table(
    path: str | os.PathLike[str],
    columns: Mapping[str, Sequence[object] | NDArray[Any]],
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
            bad = np.flatnonzero(~np.isfinite(values)).tolist()
        else:
            bad = [k for k, v in enumerate(values) if isinstance(v, (float, np.floating)) and not math.isfinite(v)]
        if bad:
            raise InputError(f"{os.fspath(path)}: column {name}: cannot write non-finite value(s) in data row(s) {format_items(k + 1 for k in bad)}")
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


#: Columns wrenchcal itself writes beside the joints in the files that hold joints — plans
#: (``config_id``), ``select``/``chosen_*.csv`` (``pool_row``), pools (``x_mm … gamma_deg``, ``layer``),
#: ``forward``'s output (``x_mm … valid``) and recordings (``t_s``, the wrench): every joint-file
#: reader accepts them (README "Files", ``docs/recording.md``), so one command's output reads as
#: another's input. Any other column is refused with its name.
JOINT_FILE_EXTRA_COLUMNS: tuple[str, ...] = (
    "config_id", "pool_row", "t_s",
    "x_mm", "y_mm", "z_mm", "alpha_deg", "beta_deg", "gamma_deg", "layer",
    "qw", "qx", "qy", "qz",
    "Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm",
    "valid",
)


def read_joint_table(
    path: str | os.PathLike[str], columns: Sequence[str], required: Sequence[str] = ()
) -> tuple[dict[str, Array], dict[str, list[str]], list[str]]:
    """Read a joint file: the joint ``columns`` (and ``required``) plus any of :data:`JOINT_FILE_EXTRA_COLUMNS`.

    Parameters
    ----------
    path : path
    columns : sequence of str
        The robot's joint columns, file units (mm, deg); parsed as finite numbers.
    required : sequence of str
        Further columns that must be present (``config_id`` for a plan).

    Returns
    -------
    numbers : dict of str to ndarray, shape (N,)
        The joint columns as read, file units.
    texts : dict of str to list of str
        Every other column present, as the file's text (in the file's order), so
        that it can be copied through unchanged.
    comments : list of str
        Comment lines before the header, without the leading ``#``.

    Raises
    ------
    InputError
        As :func:`read_table`: a column that is neither a joint nor an extra, a
        missing joint or ``required`` column, a joint cell that is not a finite number.
    """
    optional = [c for c in JOINT_FILE_EXTRA_COLUMNS if c not in columns and c not in required]
    return read_table(path, [*columns, *required], optional=optional, text_columns=[*required, *optional])


def read_joints(path: str | os.PathLike[str], columns: Sequence[str], to_si: Array) -> tuple[Array, dict[str, Array]]:
    """Read a joint file (:func:`read_joint_table`) into joints.

    Returns
    -------
    q : ndarray, shape (N, n_joints)
        Joints, SI (m, rad).
    numbers : dict of str to ndarray, shape (N,)
        The joint columns as read, file units (so that they can be written back exactly).
    """
    numbers, _, _ = read_joint_table(path, columns)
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
    data = load_json(name, "JSON parameter file")
    if not isinstance(data, dict):
        raise InputError(f"{name}: expected a JSON object of parameters")
    if "format" in data and data["format"] != PARAMETER_FORMAT:
        raise InputError(f"{name}: format {str(data['format'])[:40]!r} is not {PARAMETER_FORMAT!r}")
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
    data = load_json(name, "JSON parameter file")
    bias = data.get("sensor_bias") if isinstance(data, dict) else None
    if bias is None:
        return np.zeros(len(columns))
    if not isinstance(bias, dict) or set(bias) != set(columns):
        raise InputError(f"{name}: sensor_bias must have exactly the keys {', '.join(columns)}")
    return np.array([check_finite_number(bias[c], f"{name}: sensor_bias.{c}", MAX_WRENCH) for c in columns], dtype=float)


def read_start_bias(path: str | os.PathLike[str]) -> Array | None:
    """``calibration.bias_at_start`` of a ``--truth-out`` file, shape (6,), N and N·m; None when absent.

    Raises
    ------
    InputError
        A ``calibration`` that is not an object, or a ``bias_at_start`` that is
        not a list of 6 finite numbers within :data:`wrenchcal.checks.MAX_WRENCH`.
    """
    name = os.fspath(path)
    data = load_json(name, "JSON parameter file")
    if not isinstance(data, dict):
        raise InputError(f"{name}: expected a JSON object of parameters")
    calibration = data.get("calibration")
    if calibration is None:
        return None
    if not isinstance(calibration, dict):
        raise InputError(f"{name}: calibration must be an object, got {type(calibration).__name__}")
    start = calibration.get("bias_at_start")
    if start is None:
        return None
    if not isinstance(start, list) or len(start) != 6:
        raise InputError(f"{name}: calibration.bias_at_start must be a list of 6 numbers (N, N·m)")
    return check_wrench_values(start, f"{name}: calibration.bias_at_start")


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

    The document is :func:`parameter_document` of the same arguments.
    """
    write_json(path, parameter_document(spec, robot, p, standard_errors, description, extra))


def parameter_document(
    spec: ParameterSpec,
    robot: str,
    p: Array,
    standard_errors: Array | None = None,
    description: str = "",
    extra: Mapping[str, object] | None = None,
) -> dict[str, object]:
    """The JSON document of a parameter file for an SI parameter vector ``(P,)``.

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
    return document


@overload
def json_safe(node: dict[str, Any]) -> dict[str, Any]: ...  # noqa: E704


@overload
def json_safe(node: object) -> object: ...  # noqa: E704


def json_safe(node: object) -> object:
    """A copy of ``node`` (dicts, lists, tuples, scalars) with every non-finite float replaced by None (JSON null)."""
    if isinstance(node, dict):
        return {key: json_safe(value) for key, value in node.items()}
    if isinstance(node, (list, tuple)):
        return [json_safe(value) for value in node]
    if isinstance(node, float) and not math.isfinite(node):
        return None
    return node


def write_json(path: str | os.PathLike[str], document: object) -> None:
    """Write JSON atomically, refusing NaN and infinity (use null)."""
    text = json.dumps(document, indent=2, allow_nan=False)
    with atomic_write(path) as stream:
        stream.write(text + "\n")
