"""Every command driven with random argument vectors and small random files (issue 9).

For each example: a fresh folder of small files (valid joint, plan, recording and
parameter files, damaged copies of them, random text and bytes, a folder, a
symlink), and a random argument vector for one command, built from that
command's own options (so commands added later are driven too) mixed with
options of other commands and junk. The promises checked:

* the exit status is 0, 2, 3 or 4 — nothing else, no traceback;
* at most 2 diagnostic lines on stderr (``wrenchcal: …`` or ``warning: …``;
  progress lines do not count), and a failed run ends with its ``wrenchcal:`` line;
* no input changed, and no partial output: no temporary left behind, and a
  failed run adds no file at all.

``reproduce`` is left out (its one path check is tested in ``test_safety``); the
pool-sampling commands get a small ``--pool-size`` first, so that examples stay fast.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import click
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wrenchcal.cli import main

FILES = ("joints.csv", "plan.csv", "rec.csv", "params.json", "truth.json", "junk.csv", "junk.json", "bytes.bin", "empty.csv", "folder", "link.csv")
NEW_NAMES = ("out.csv", "out.json", "new/out.csv", "rec.csv", "plan.csv", "folder", "link.csv", "out_report.md", "joints.csv/x.csv", "/proc/x.csv")
JUNK = ("", "-1", "0", "1", "1.5", "nan", "inf", "1e400", "1_2", "１２", "O7", "o1", "--", "-", "é", "a,b", "/dev/zero", "/nonexistent/x")
COMMANDS = sorted(name for name in main.commands if name != "reproduce")


@pytest.fixture(scope="module")
def seed_files(tmp_path_factory) -> dict[str, bytes]:
    """Valid small files made by the commands themselves."""
    folder = tmp_path_factory.mktemp("seed")
    runner = CliRunner()
    plan = folder / "plan.csv"
    assert runner.invoke(main, ["plan", "--n", "12", "--pool-size", "300", "--out", str(plan)]).exit_code == 0
    assert runner.invoke(main, ["simulate-recording", "--plan", str(plan), "--out", str(folder / "rec.csv"), "--truth-out", str(folder / "truth.json"), "--samples", "4"]).exit_code == 0
    lines = plan.read_text().splitlines()
    header = next(k for k, line in enumerate(lines) if not line.startswith("#"))
    joints = [",".join(line.split(",")[1:]) for line in lines[header:]]
    (folder / "joints.csv").write_text("\n".join(joints) + "\n")
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def _damage(data: bytes, draw) -> bytes:
    """A valid file with one line dropped, repeated, cut or a cell replaced."""
    lines = data.decode().splitlines()
    k = draw(st.integers(0, len(lines) - 1))
    how = draw(st.sampled_from(["drop", "repeat", "cut", "cell", "none"]))
    if how == "drop":
        del lines[k]
    elif how == "repeat":
        lines.insert(k, lines[k])
    elif how == "cut":
        lines[k] = lines[k][: len(lines[k]) // 2]
    elif how == "cell":
        cells = lines[k].split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(JUNK))
        lines[k] = ",".join(cells)
    return ("\n".join(lines) + "\n").encode()


@st.composite
def folders(draw, seed: dict[str, bytes]) -> dict[str, bytes]:
    """The content of each small file of one example."""
    made = {}
    for name, source in (("joints.csv", "joints.csv"), ("plan.csv", "plan.csv"), ("rec.csv", "rec.csv"), ("truth.json", "truth.json")):
        made[name] = _damage(seed[source], draw) if draw(st.booleans()) else seed[source]
    made["params.json"] = draw(st.sampled_from([seed["truth.json"], b"[1, 2]", b'{"m_kg": 1' + b"0" * 400 + b"}", b"[" * 5000, b'{"a": 1, "a": 2}', b"{}"]))
    made["junk.csv"] = draw(st.text(alphabet=st.sampled_from(list("q1_mmFxN,.-0123456789#\n\"e ")), max_size=200)).encode()
    made["junk.json"] = draw(st.from_regex(r"\A[\[\]{}\":,0-9a-z .-]{0,60}\Z")).encode()
    made["bytes.bin"] = draw(st.binary(max_size=200))
    made["empty.csv"] = b""
    return made


def _value(param: click.Parameter, draw) -> list[str]:
    """A value for ``param``: mostly of its type, sometimes junk."""
    if isinstance(param, click.Option) and param.is_flag:
        return []
    kind = param.type
    if draw(st.integers(0, 5)) == 0:
        return [draw(st.sampled_from(JUNK))]
    if isinstance(kind, click.Path):
        return [draw(st.sampled_from(FILES + NEW_NAMES))]
    if isinstance(kind, click.Choice):
        return [draw(st.sampled_from(list(kind.choices)))]
    if isinstance(kind, (click.IntRange, type(click.INT))):
        return [str(draw(st.integers(-2, 40)))]
    if isinstance(kind, (click.FloatRange, type(click.FLOAT))):
        return [str(draw(st.floats(-1, 5, allow_nan=False)))]
    return [draw(st.sampled_from(("medrue", "ur5e", "/joint_states", "/wrench", "q1,q2,q3,q4,q5,q6") + FILES))]


@st.composite
def argument_vectors(draw) -> list[str]:
    name = draw(st.sampled_from(COMMANDS))
    command = main.commands[name]
    params = [p for p in command.params if isinstance(p, click.Option) and p.name != "help"]
    args = [name]
    if any("--pool-size" in p.opts for p in params):
        args += ["--pool-size", str(draw(st.integers(1, 200)))]
    for param in draw(st.lists(st.sampled_from(params), max_size=8)) if params else []:
        args += [param.opts[0], *_value(param, draw)]
    if draw(st.integers(0, 7)) == 0:  # an option of another command, a stray word
        args.insert(draw(st.integers(1, len(args))), draw(st.sampled_from(["--bogus", "--seed", "extra", "--out", "-x"])))
    return args


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {os.fspath(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file() and not p.is_symlink()}


def _check_one(seed: dict[str, bytes], content: dict[str, bytes], args: list[str]) -> None:
    with tempfile.TemporaryDirectory() as top:
        folder = Path(top)
        for name, data in content.items():
            (folder / name).write_bytes(data)
        (folder / "folder").mkdir()
        (folder / "link.csv").symlink_to(folder / "rec.csv")
        before = _snapshot(folder)
        old = os.getcwd()
        os.chdir(folder)
        try:
            result = CliRunner().invoke(main, args)
        finally:
            os.chdir(old)
        stderr = result.stderr
        assert result.exit_code in (0, 2, 3, 4), (args, result.exit_code, result.output, result.exception)
        assert result.exception is None or isinstance(result.exception, SystemExit), (args, repr(result.exception))
        assert "Traceback" not in result.output, (args, result.output)
        diagnostics = [line for line in stderr.splitlines() if line.startswith(("wrenchcal:", "warning:"))]
        assert len(diagnostics) <= 2, (args, stderr)
        if result.exit_code != 0:
            assert stderr.splitlines()[-1].startswith("wrenchcal: "), (args, stderr)
        after = _snapshot(folder)
        changed = [name for name in before if after.get(name) != before[name] and name not in _outputs(args, folder)]
        assert not changed, (args, changed, stderr)
        left = [name for name in after if Path(name).name.startswith(".") and name.endswith(".tmp")]
        assert not left, (args, left)
        if result.exit_code != 0:
            assert after == before, (args, sorted(set(after) ^ set(before)), stderr)


def _outputs(args: list[str], folder: Path) -> set[str]:
    """Files (relative to ``folder``, symlinks resolved) given to output options, with calibrate's side files.

    A successful run may replace these.
    """
    named = set()
    for k, word in enumerate(args[:-1]):
        if word in ("--out", "--json", "--pool-out", "--truth-out"):
            out = Path(args[k + 1])
            for path in [out] + [out.with_name(out.stem + s) for s in ("_residuals.csv", "_report.md", "_report.html")]:
                named.add(os.path.relpath(os.path.realpath(folder / path), os.path.realpath(folder)))
    return named


_SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large], derandomize=True)


@settings(max_examples=40, **_SETTINGS)
@given(data=st.data())
def test_random_command_lines_keep_the_promises(seed_files, data) -> None:
    _check_one(seed_files, data.draw(folders(seed_files)), data.draw(argument_vectors()))


@pytest.mark.slow
@settings(max_examples=400, **(_SETTINGS | {"derandomize": False}))
@given(data=st.data())
def test_many_random_command_lines_keep_the_promises(seed_files, data) -> None:
    _check_one(seed_files, data.draw(folders(seed_files)), data.draw(argument_vectors()))
