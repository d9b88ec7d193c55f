"""Safety of files and a one-line answer to every mistake (issue 9).

Every case runs the real command through click's CliRunner and checks the three
promises of the README: exit status, one line on stderr, and the files — inputs
unchanged, no output (or partial output) left behind.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import assert_signal_unwinds, sample_valid_q
from wrenchcal.calibrate import CalibrationFailed as OldCalibrationFailed
from wrenchcal.cli import main
from wrenchcal.errors import CalibrationFailed, InputError, VerdictError, WrenchcalError, format_items, one_line
from wrenchcal.io import InputError as OldInputError
from wrenchcal.io import FOLDER_MANIFEST, atomic_write, check_paths, output_transaction, read_parameters, read_table, staged_folder, write_folder_manifest
from wrenchcal.robots.medrue import MEDRUE_PARAMETERS, MedRUE

JOINTS = ["q1_mm", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg"]


# -- fixtures: small valid files --------------------------------------------------------
@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    """joints.csv, plan.csv (12 valid configurations), rec.csv, truth.json, nominal.json."""
    robot = MedRUE()
    folder = tmp_path_factory.mktemp("files")
    q = sample_valid_q(robot, 12, seed=3) / robot.joints.to_si
    header = ",".join(JOINTS)
    rows = [",".join(repr(float(v)) for v in row) for row in q]
    (folder / "joints.csv").write_text(header + "\n" + "\n".join(rows) + "\n")
    (folder / "plan.csv").write_text("config_id," + header + "\n" + "\n".join(f"c{k + 1:03d},{r}" for k, r in enumerate(rows)) + "\n")
    result = CliRunner().invoke(main, ["simulate-recording", "--plan", str(folder / "plan.csv"), "--out", str(folder / "rec.csv"), "--truth-out", str(folder / "truth.json"), "--samples", "5"])
    assert result.exit_code == 0, result.output
    (folder / "nominal.json").write_text(json.dumps({"format": "wrenchcal-parameters/1", "robot": "medrue", "parameters": MEDRUE_PARAMETERS.to_file_units(MEDRUE_PARAMETERS.nominal)}))
    return folder


@pytest.fixture()
def work(files, tmp_path, monkeypatch) -> Path:
    """A fresh copy of the files in the current directory."""
    for path in files.iterdir():
        (tmp_path / path.name).write_bytes(path.read_bytes())
    monkeypatch.chdir(tmp_path)
    return tmp_path


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden temporaries included) with its bytes."""
    return {os.fspath(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file() and not p.is_symlink()}


def run(args: list[str]) -> SimpleNamespace:
    """Invoke wrenchcal; stderr separately."""
    result = CliRunner().invoke(main, args)
    stderr = result.stderr if hasattr(result, "stderr") else result.output
    return SimpleNamespace(code=result.exit_code, stderr=stderr, output=result.output, exception=result.exception)


def assert_refused(work: Path, args: list[str], message: str, code: int = 2) -> str:
    """Exit ``code``, exactly one `wrenchcal: ...` line naming ``message``, files untouched."""
    before = snapshot(work)
    result = run(args)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.code == code, result.output
    errors = [line for line in lines if line.startswith("wrenchcal: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], result.stderr  # progress lines may come before
    assert message in errors[0], errors[0]
    assert len(errors[0]) < 220, errors[0]
    assert "Traceback" not in result.output
    assert snapshot(work) == before, "files changed"
    return errors[0]


# -- 1. an output that is an input, or another output -------------------------------------
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["calibrate", "--data", "rec.csv", "--out", "rec.csv"], "same file as the input --data"),
        (["calibrate", "--data", "x_residuals.csv", "--out", "x.json"], "--out's side file x_residuals.csv is the same file as the input --data"),
        (["calibrate", "--data", "x_report.md", "--out", "x.json"], "--out's side file x_report.md"),
        (["calibrate", "--data", "x_report.html", "--out", "x.json"], "x_report.html"),
        (["calibrate", "--data", "rec.csv", "--params", "nominal.json", "--out", "nominal.json"], "the input --params"),
        (["bag2csv", "--bag", "g.bag", "--joint-topic", "/j", "--wrench-topic", "/w", "--out", "g.bag"], "the input --bag"),
        (["validate", "--params", "truth.json", "--data", "rec.csv", "--json", "rec.csv"], "the input --data"),
        (["simulate-recording", "--plan", "plan.csv", "--out", "plan.csv"], "the input --plan"),
        (["simulate-recording", "--plan", "plan.csv", "--out", "r.csv", "--truth-out", "r.csv"], "are the same file"),
        (["simulate-recording", "--plan", "plan.csv", "--out", "r.csv", "--actual", "truth.json", "--truth-out", "truth.json"], "the input --actual"),
        (["forward", "--joints", "joints.csv", "--out", "joints.csv"], "the input --joints"),
        (["forward", "--joints", "joints.csv", "--out", "./sub/../joints.csv"], "the input --joints"),
        (["forward", "--joints", "joints.csv", "--params", "nominal.json", "--out", "nominal.json"], "the input --params"),
        (["select", "--n", "12", "--out", "s.csv", "--pool-out", "s.csv"], "are the same file"),
        (["select", "--n", "12", "--pool", "joints.csv", "--out", "joints.csv"], "the input --pool"),
        (["select", "--n", "12", "--out", "s.json", "--json", "s.json"], "are the same file"),
        (["plan", "--n", "12", "--pool", "joints.csv", "--out", "joints.csv"], "the input --pool"),
        (["identifiability", "--pool", "joints.csv", "--json", "joints.csv"], "the input --pool"),
        (["still", "--joints", "joints.csv", "--wrench", "rec.csv", "--out", "rec.csv"], "the input --wrench"),
        (["still", "--joints", "joints.csv", "--wrench", "rec.csv", "--out", "joints.csv"], "the input --joints"),
        (["forward", "--joints", "joints.csv", "--robot", "robot.toml", "--out", "robot.toml"], "the input --robot"),
        (["reproduce", "--robot", "sub/robot.toml", "--out", "sub"], "holds the input --robot"),
    ],
)
def test_an_output_that_is_an_input_or_another_output_is_refused(work, args, message) -> None:
    (work / "sub").mkdir()
    (work / "robot.toml").write_text("precious\n")
    (work / "sub" / "robot.toml").write_text("precious\n")
    for side in ("x_residuals.csv", "x_report.md", "x_report.html", "g.bag"):
        (work / side).write_text("precious\n")
    assert_refused(work, args, message)


def test_symlinks_and_hard_links_to_an_input_are_the_input(work) -> None:
    (work / "link.csv").symlink_to(work / "joints.csv")
    os.link(work / "joints.csv", work / "hard.csv")
    assert_refused(work, ["forward", "--joints", "joints.csv", "--out", "link.csv"], "same file as the input --joints")
    assert_refused(work, ["forward", "--joints", "joints.csv", "--out", "hard.csv"], "same file as the input --joints")
    assert_refused(work, ["forward", "--joints", "link.csv", "--out", "joints.csv"], "same file as the input --joints")


def test_reproduce_refuses_a_folder_that_holds_an_input_or_cannot_be_made(work) -> None:
    assert_refused(work, ["reproduce", "--quick", "--out", "plan.csv/rep"], "is a file, not a folder")
    assert_refused(work, ["reproduce", "--quick", "--out", "plan.csv"], "'--out'")


def test_check_paths_refuses_an_input_inside_an_output_folder(tmp_path) -> None:
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "robot.toml").write_text("x")
    with pytest.raises(InputError, match="holds the input --robot"):
        check_paths({"--robot": tmp_path / "rep" / "robot.toml"}, {}, {"--out": tmp_path / "rep"})


@pytest.mark.parametrize("command", [["reproduce", "--quick"], ["sweep", "--n", "12", "--index", "O1", "--monte-carlo", "1"]])
def test_a_folder_of_the_users_files_is_never_replaced(work, command) -> None:
    """``--out DIR`` replaces DIR as a whole: refused for the current folder and for a folder of files wrenchcal did not write."""
    (work / "arm").mkdir()
    (work / "arm" / "notes.txt").write_text("precious\n")
    (work / "hidden").mkdir()
    (work / "hidden" / ".keep").write_text("")
    (work / "fake").mkdir()
    (work / "fake" / "results.json").mkdir()  # a marker's name is no proof
    (work / "fake" / "sweep.csv").write_text("")
    assert_refused(work, [*command, "--out", "."], "is the current folder or holds it")
    assert_refused(work, [*command, "--out", str(work)], "is the current folder or holds it")
    assert_refused(work, [*command, "--out", "arm"], "holds files wrenchcal did not write (notes.txt)")
    assert_refused(work, [*command, "--out", "hidden/"], "holds files wrenchcal did not write (.keep)")
    assert_refused(work, [*command, "--out", "fake"], "holds a report without the list of its files")  # refused all the same


def test_an_earlier_report_with_a_file_added_or_changed_is_not_replaced(work) -> None:
    """The manifest lists what wrenchcal wrote: a recording saved into the report, or an edited file, stops the run."""
    _earlier_report(work / "rep", {"results.json": "{}", "chosen_O1.csv": "a\n"})
    (work / "rep" / "recording.csv").write_text("the user's data\n")
    (work / "rep" / "we\nird.txt").write_text("")
    line = assert_refused(work, ["reproduce", "--quick", "--out", "rep"], "holds files wrenchcal did not write (recording.csv, 'we\\nird.txt')")
    assert "\n" not in line
    _earlier_report(work / "rep2", {"results.json": "{}", "report.md": "# report\n"})
    (work / "rep2" / "report.md").write_text("# my notes on the report\n")
    assert_refused(work, ["reproduce", "--quick", "--out", "rep2"], "files changed since wrenchcal wrote them (report.md)")
    (work / "legacy").mkdir()
    (work / "legacy" / "results.json").write_text("{}")  # a report of an earlier version: no list of its files
    assert_refused(work, ["reproduce", "--quick", "--out", "legacy"], "holds a report without the list of its files (.wrenchcal-folder.json")
    _earlier_report(work / "sw", {"sweep.csv": "x\n"}, command="sweep")
    assert_refused(work, ["reproduce", "--quick", "--out", "sw"], "holds the output of wrenchcal sweep, which reproduce would replace")


def test_a_file_saved_into_the_report_during_the_run_is_kept_and_so_is_the_new_output(work, monkeypatch) -> None:
    """The folder is checked again at the end: changed meanwhile, it is left alone and the new output goes beside it."""
    _earlier_report(work / "rep", {"results.json": '{"seed": 5}'})

    def write(study, out: Path) -> dict:
        (out / "results.json").write_text('{"seed": 6}')
        (work / "rep" / "notes.txt").write_text("saved while the study ran\n")
        return {"seed": 6, "task_index": None}

    _fake_study(monkeypatch, write)
    result = run(["reproduce", "--out", "rep"])
    assert result.code == 2, result.output
    assert "rep: changed during the run (holds files wrenchcal did not write (notes.txt)): left as it was; the new output is in rep.new-" in result.stderr
    assert (work / "rep" / "notes.txt").read_text() == "saved while the study ran\n"
    assert (work / "rep" / "results.json").read_text() == '{"seed": 5}'
    kept = [p for p in work.iterdir() if p.name.startswith("rep.new-")]
    assert len(kept) == 1 and (kept[0] / "results.json").read_text() == '{"seed": 6}' and str(kept[0].name) in result.stderr
    assert not [p for p in work.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize(
    "manifest",
    ['{"format": "wrenchcal-folder/1", "command": "reproduce", "files": {"results.json": {"bytes": Infinity, "sha256": "x"}}}', "[" * 100_000, None],
    ids=["infinite-bytes", "deeply-nested", "a-pipe"],
)
def test_a_damaged_list_of_files_is_refused_in_one_line(work, manifest) -> None:
    (work / "rep").mkdir()
    (work / "rep" / "results.json").write_text("{}")
    if manifest is None:
        os.mkfifo(work / "rep" / FOLDER_MANIFEST)  # opening it would block
    else:
        (work / "rep" / FOLDER_MANIFEST).write_text(manifest)
    assert_refused(work, ["reproduce", "--quick", "--out", "rep"], "holds a report without the list of its files")


def test_an_added_folder_even_empty_or_unreadable_is_not_replaced(work) -> None:
    _earlier_report(work / "rep", {"results.json": "{}"})
    (work / "rep" / "mine").mkdir()
    assert_refused(work, ["reproduce", "--quick", "--out", "rep"], "holds files wrenchcal did not write (mine)")
    (work / "rep" / "mine" / "diary.txt").write_text("x")
    (work / "rep" / "mine").chmod(0)
    try:
        if os.geteuid() != 0:  # root lists it all the same
            assert_refused(work, ["reproduce", "--quick", "--out", "rep"], "holds files wrenchcal did not write (mine)")
    finally:
        (work / "rep" / "mine").chmod(0o755)


def test_an_output_folder_holding_the_robot_files_urdf_is_refused(work) -> None:
    """The URDF a robot file names is an input too, even when the robot file lies elsewhere."""
    _earlier_report(work / "arm", {"results.json": "{}"})
    (work / "arm" / "arm.urdf").write_text("<robot name='a'/>\n")
    (work / "robot.toml").write_text('[robot]\nname = "a"\nurdf = "arm/arm.urdf"\n')
    assert_refused(work, ["reproduce", "--quick", "--robot", "robot.toml", "--out", "arm"], "holds the input --robot's URDF")


def test_an_empty_folder_or_an_earlier_report_is_replaced(work, monkeypatch) -> None:
    (work / "empty").mkdir()
    _earlier_report(work / "old", {"results.json": '{"seed": 5}', "gone.csv": "deleted by the user"})
    (work / "old" / "gone.csv").unlink()  # a file of the report deleted: nothing of the user's is lost
    _fake_study(monkeypatch, lambda study, out: (out / "results.json").write_text("{}") and {"seed": 6, "task_index": None})
    for folder in ("empty", "old", "old"):  # twice: a report this version wrote is replaced too
        result = run(["reproduce", "--out", folder])
        assert result.code == 0, result.output
        assert sorted(p.name for p in (work / folder).iterdir()) == [FOLDER_MANIFEST, "results.json"]


# -- 2. reproduce: one complete run or nothing -------------------------------------------
def _earlier_report(folder: Path, files: dict[str, str], command: str = "reproduce") -> None:
    """A folder as an earlier ``command`` left it: ``files`` and wrenchcal's list of them."""
    folder.mkdir()
    for name, text in files.items():
        (folder / name).write_text(text)
    write_folder_manifest(folder, command)


def _fake_study(monkeypatch, write) -> None:
    import wrenchcal.report.study_report as study_report
    import wrenchcal.study as study

    monkeypatch.setattr(study, "run_study", lambda *a, **k: SimpleNamespace(times=SimpleNamespace(seconds={"all": 0.0})))
    monkeypatch.setattr(study_report, "write_study", write)


def test_a_failed_reproduce_leaves_the_older_report_untouched(work, monkeypatch) -> None:
    _earlier_report(work / "rep", {"results.json": '{"seed": 5}'})

    def write(study, out: Path) -> None:
        (out / "pool_whole.csv").write_text("seed 6")
        with atomic_write(out / "results.json") as stream:
            stream.write('{"seed": 6}')
        raise InputError("Singular matrix while writing the report")

    _fake_study(monkeypatch, write)
    assert_refused(work, ["reproduce", "--out", "rep"], "Singular matrix")
    assert sorted(p.name for p in work.iterdir() if p.name.startswith(".")) == []


def test_an_interrupted_reproduce_leaves_the_older_report_untouched(work, monkeypatch) -> None:
    _earlier_report(work / "rep", {"results.json": '{"seed": 5}'})

    def write(study, out: Path) -> None:
        (out / "results.json").write_text('{"seed": 6}')
        raise KeyboardInterrupt

    _fake_study(monkeypatch, write)
    assert_refused(work, ["reproduce", "--out", "rep"], "wrenchcal: interrupted", code=130)


def test_a_finished_reproduce_replaces_the_whole_folder(work, monkeypatch) -> None:
    _earlier_report(work / "rep", {"results.json": '{"seed": 5}', "stale.csv": "from an older run"})

    def write(study, out: Path) -> dict:
        (out / "results.json").write_text('{"seed": 6}')
        return {"seed": 6, "task_index": None}  # write_study returns results.json's content

    _fake_study(monkeypatch, write)
    result = run(["reproduce", "--out", "rep"])
    assert result.code == 0, result.output
    assert sorted(p.name for p in (work / "rep").iterdir()) == [FOLDER_MANIFEST, "results.json"]
    assert (work / "rep" / "results.json").read_text() == '{"seed": 6}'
    assert not [p for p in work.iterdir() if p.name.startswith(".")]


def test_staged_folder_swaps_whole_folders(tmp_path) -> None:
    target = tmp_path / "out"
    with staged_folder(target, "sweep") as staging:
        (staging / "a.txt").write_text("1")
    assert sorted(p.name for p in target.iterdir()) == [FOLDER_MANIFEST, "a.txt"]
    manifest = json.loads((target / FOLDER_MANIFEST).read_text())
    assert manifest["format"] == "wrenchcal-folder/1" and manifest["command"] == "sweep" and list(manifest["files"]) == ["a.txt"]
    assert manifest["files"]["a.txt"]["bytes"] == 1
    with pytest.raises(RuntimeError):
        with staged_folder(target) as staging:
            (staging / "b.txt").write_text("2")
            raise RuntimeError("boom")
    assert sorted(p.name for p in target.iterdir()) == [FOLDER_MANIFEST, "a.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


# -- 3. what used to be tracebacks ---------------------------------------------------------
def _parameter_file(work: Path, name: str, edit) -> str:
    document = json.loads((work / "truth.json").read_text())
    edit(document)
    (work / name).write_text(json.dumps(document))
    return name


def test_huge_json_integers_are_refused(work) -> None:
    huge = "1" + "0" * 400
    text = (work / "truth.json").read_text()
    document = json.loads(text)
    document["parameters"]["m_kg"] = 0
    (work / "m.json").write_text(json.dumps(document).replace('"m_kg": 0', f'"m_kg": {huge}'))
    assert_refused(work, ["forward", "--joints", "joints.csv", "--params", "m.json", "--out", "o.csv"], "m_kg")
    document = json.loads(text)
    document["sensor_bias"]["Fx_N"] = 0
    (work / "b.json").write_text(json.dumps(document).replace('"Fx_N": 0', f'"Fx_N": {huge}'))
    assert_refused(work, ["validate", "--params", "b.json", "--data", "rec.csv"], "sensor_bias.Fx_N")


def test_deeply_nested_json_is_refused(work) -> None:
    (work / "deep.json").write_text("[" * 100_000)
    assert_refused(work, ["forward", "--joints", "joints.csv", "--params", "deep.json", "--out", "o.csv"], "nested too deeply")
    (work / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    assert_refused(work, ["forward", "--joints", "joints.csv", "--params", "deep.json", "--out", "o.csv"], "deep.json")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("[1, 2]", "expected a JSON object"),
        (None, "calibration must be an object"),
    ],
)
def test_malformed_actual_files_are_refused(work, content, message) -> None:
    if content is None:
        _parameter_file(work, "a.json", lambda d: d.update(calibration="oops"))
    else:
        (work / "a.json").write_text(content)
    assert_refused(work, ["simulate-recording", "--plan", "plan.csv", "--out", "r.csv", "--actual", "a.json"], message)


@pytest.mark.parametrize(
    ("out", "message"),
    [
        ("/proc/f.csv", "cannot write in /proc"),
        ("/sys/f.csv", "cannot write in /sys"),
        ("joints.csv/x.csv", "is a file, not a folder"),
    ],
)
def test_outputs_that_cannot_be_written_are_refused_before_any_work(work, out, message) -> None:
    if out.startswith("/sys") and os.access("/sys", os.W_OK) and os.getuid() != 0:
        pytest.skip("a writable /sys")
    assert_refused(work, ["forward", "--joints", "joints.csv", "--out", out], message)
    assert_refused(work, ["identifiability", "--pool", "joints.csv", "--json", out[: -len(".csv")] + ".json"], "--json")


def test_a_side_file_that_is_a_folder_is_refused_and_nothing_is_written(work) -> None:
    (work / "c_report.md").mkdir()
    assert_refused(work, ["calibrate", "--data", "rec.csv", "--out", "c.json"], "c_report.md: is a folder")
    assert not (work / "c.json").exists() and not (work / "c_residuals.csv").exists()


def test_a_command_that_fails_after_writing_leaves_no_new_file(work, monkeypatch) -> None:
    import wrenchcal.recording as recording

    real = recording.write_recording

    def then_fail(*args, **kwargs):
        real(*args, **kwargs)
        raise InputError("failed after writing")

    monkeypatch.setattr(recording, "write_recording", then_fail)
    assert_refused(work, ["simulate-recording", "--plan", "plan.csv", "--out", "new/r.csv", "--truth-out", "t.json"], "failed after writing")
    assert not (work / "new").exists()


def test_output_transaction_commits_only_on_success(tmp_path) -> None:
    with pytest.raises(ValueError):
        with output_transaction():
            with atomic_write(tmp_path / "a.txt") as stream:
                stream.write("a")
            assert not (tmp_path / "a.txt").exists()  # pending until the end
            raise ValueError("later failure")
    assert list(tmp_path.iterdir()) == []
    with output_transaction():
        with atomic_write(tmp_path / "a.txt") as stream:
            stream.write("a")
    assert (tmp_path / "a.txt").read_text() == "a"


def test_success_lines_are_printed_after_the_commit_and_never_for_outputs_that_did_not_appear(tmp_path, capsys, monkeypatch) -> None:
    import wrenchcal.io as io

    with output_transaction():
        with atomic_write(tmp_path / "a.txt") as stream:
            stream.write("a")
        io.report_written(f"wrote {tmp_path / 'a.txt'}")
        assert capsys.readouterr().err == ""  # held: the file is not in place yet
    assert capsys.readouterr().err == f"wrote {tmp_path / 'a.txt'}\n"
    assert (tmp_path / "a.txt").exists()

    def refuse(tmp: str, target: str) -> None:
        raise PermissionError(13, "Permission denied", target)

    monkeypatch.setattr(io, "_put_in_place", refuse)
    with pytest.raises(InputError, match="cannot put the outputs in place"):
        with output_transaction():
            with atomic_write(tmp_path / "b.txt") as stream:
                stream.write("b")
            io.report_written(f"wrote {tmp_path / 'b.txt'}")
    assert capsys.readouterr().err == ""
    assert not (tmp_path / "b.txt").exists()
    done: list[str] = []
    with pytest.raises(InputError, match="cannot put the outputs in place"):
        with output_transaction():
            with atomic_write(tmp_path / "b.txt") as stream:
                stream.write("b")
            io.after_commit(lambda: done.append("removed the earlier run's figures"))
    assert done == []  # an action held for after the commit is dropped with the outputs
    io.report_written("outside a transaction: at once")
    assert capsys.readouterr().err == "outside a transaction: at once\n"


def test_a_verdict_prints_its_success_line_before_the_verdict(tmp_path, capsys) -> None:
    import wrenchcal.io as io

    with pytest.raises(VerdictError):
        with output_transaction():
            with atomic_write(tmp_path / "c.txt") as stream:
                stream.write("c")
            io.report_written("wrote c.txt")
            raise VerdictError("inconsistent: (files written, marked)")
    assert capsys.readouterr().err == "wrote c.txt\n"
    assert (tmp_path / "c.txt").exists()


def test_non_regular_and_oversized_inputs_are_refused(work, monkeypatch) -> None:
    assert_refused(work, ["forward", "--joints", "/dev/zero", "--out", "o.csv"], "not a regular file")
    import wrenchcal.io as io

    monkeypatch.setattr(io, "MAX_INPUT_BYTES", 100)
    assert_refused(work, ["forward", "--joints", "joints.csv", "--out", "o.csv"], "over wrenchcal's input limit")


@pytest.mark.slow
def test_a_20000_row_plan_is_simulated_without_an_n_by_n_table(work) -> None:
    robot = MedRUE()
    q = np.tile(sample_valid_q(robot, 40, seed=4), (500, 1)) / robot.joints.to_si
    (work / "big.csv").write_text("config_id," + ",".join(JOINTS) + "\n" + "\n".join(f"p{k},{','.join(repr(float(v)) for v in row)}" for k, row in enumerate(q)) + "\n")
    result = run(["simulate-recording", "--plan", "big.csv", "--out", "big_rec.csv", "--samples", "1"])
    assert result.code == 0, result.output
    assert sum(1 for _ in open(work / "big_rec.csv")) > 20_000


def test_consecutive_move_times_equal_the_table() -> None:
    from wrenchcal.plan import consecutive_move_times, move_times

    q = np.random.default_rng(0).normal(size=(30, 6))
    speeds = np.linspace(1, 2, 6)
    np.testing.assert_array_equal(consecutive_move_times(q, speeds), move_times(q, speeds)[np.arange(29), np.arange(1, 30)])


# -- 4. degenerate inputs ---------------------------------------------------------------------
def test_a_trailing_comma_names_the_empty_column(work) -> None:
    """A header (and rows) ending in a comma have an empty column: the message says so, not "unknown column(s):  "."""
    lines = (work / "plan.csv").read_text().splitlines()
    (work / "comma.csv").write_text("\n".join(line + "," for line in lines) + "\n")
    assert_refused(work, ["simulate-recording", "--plan", "comma.csv", "--out", "r.csv"], "unknown column(s): (an empty name: a trailing comma?)")


def test_a_pool_with_duplicate_rows_is_refused(work) -> None:
    lines = (work / "joints.csv").read_text().splitlines()
    (work / "dup.csv").write_text("\n".join([lines[0]] + [lines[1]] * 40) + "\n")
    assert_refused(work, ["select", "--n", "6", "--pool", "dup.csv", "--out", "s.csv"], "repeat an earlier configuration")
    assert_refused(work, ["plan", "--n", "6", "--pool", "dup.csv", "--out", "s.csv"], "repeat an earlier configuration")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["parameters"].update(L11_mm=5000.0), "cannot assemble"),
        (lambda d: d["parameters"].update(dq2_deg=90.0), "outside its workspace limits"),
        (lambda d: d["parameters"].update(m_kg=1e300), "gravity wrench exceeds"),
        (lambda d: d["calibration"].update(bias_at_start=[True] * 6), "bias_at_start[0] must be a number"),
        (lambda d: d["calibration"].update(bias_at_start=[1e308] * 6), "beyond"),
        (lambda d: d["calibration"].update(bias_at_start=["1"] * 6), "must be a number"),
        (lambda d: d["calibration"].update(bias_at_start=[1.0] * 5), "6 numbers"),
        (lambda d: d.update(format="wrenchcal-parameters/2"), "is not 'wrenchcal-parameters/1'"),
    ],
)
def test_degenerate_actual_robots_are_refused(work, edit, message) -> None:
    _parameter_file(work, "a.json", edit)
    assert_refused(work, ["simulate-recording", "--plan", "plan.csv", "--out", "r.csv", "--actual", "a.json"], message)


def test_repeated_json_keys_are_refused(work) -> None:
    text = (work / "nominal.json").read_text().replace('"m_kg": ', '"m_kg": 1.0, "m_kg": ', 1)
    (work / "dup.json").write_text(text)
    assert_refused(work, ["forward", "--joints", "joints.csv", "--params", "dup.json", "--out", "o.csv"], "repeated key(s) 'm_kg'")
    (work / "nan.json").write_text((work / "nominal.json").read_text().replace('"m_kg": 0.365', '"m_kg": NaN'))
    assert_refused(work, ["forward", "--joints", "joints.csv", "--params", "nan.json", "--out", "o.csv"], "non-finite or non-numeric value for key(s): m_kg")


def test_the_format_tag_is_checked_when_present(work) -> None:
    document = json.loads((work / "nominal.json").read_text())
    document["format"] = "something-else"
    (work / "f.json").write_text(json.dumps(document))
    with pytest.raises(InputError, match="format 'something-else'"):
        read_parameters(work / "f.json", MEDRUE_PARAMETERS, "medrue")
    del document["format"]
    (work / "f.json").write_text(json.dumps(document))
    read_parameters(work / "f.json", MEDRUE_PARAMETERS, "medrue")


# -- 5. messages ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["select", "--index", "o1", "--out", "s.csv"], "'--index'"),
        (["select", "--n", "1.5", "--out", "s.csv"], "'--n'"),
        (["select", "--n", "0", "--out", "s.csv"], "'--n'"),
        (["identifiability", "--pool-size", "0"], "'--pool-size'"),
        (["forward", "--joints", ".", "--out", "o.csv"], "'--joints'"),
        (["forward", "--joints", "joints.csv", "--out", "o.csv", "--frobnicate"], "--frobnicate"),
        (["forward", "--joints", "joints.csv"], "'--out'"),
        (["plan", "--seed", "-1", "--out", "p.csv"], "'--seed'"),
        (["frobnicate"], "frobnicate"),
        (["reproduce", "--samples", "0"], "'--samples'"),
        (["reproduce", "--quick", "--bound-sigmas", "inf"], "'--bound-sigmas'"),
    ],
)
def test_usage_errors_are_one_line_naming_the_option(work, args, message) -> None:
    line = assert_refused(work, args, message)
    assert line.startswith("wrenchcal: error: ")


def test_messages_name_the_culprit_in_under_200_characters() -> None:
    assert len(one_line("x" * 1000)) == 200
    assert format_items(range(100)) == "0, 1, 2, 3, 4, 5, 6, 7, … (100 in all)"
    from wrenchcal.identify import _check_vector

    with pytest.raises(ValueError) as info:
        _check_vector("weights", np.full(5000, np.nan), "(M,)")
    assert "weights" in str(info.value) and len(str(info.value)) < 200


def test_non_finite_output_names_the_file_and_column(tmp_path) -> None:
    from wrenchcal.io import write_table

    with pytest.raises(InputError, match=r"o.csv: column x_mm: cannot write non-finite value\(s\) in data row\(s\) 2"):
        write_table(tmp_path / "o.csv", {"x_mm": np.array([1.0, np.nan])})


# -- 6. manners -------------------------------------------------------------------------------
def test_outputs_honour_the_umask(work) -> None:
    old = os.umask(0o027)
    try:
        assert run(["forward", "--joints", "joints.csv", "--out", "o.csv"]).code == 0
    finally:
        os.umask(old)
    assert (work / "o.csv").stat().st_mode & 0o777 == 0o640
    os.chmod(work / "o.csv", 0o604)
    assert run(["forward", "--joints", "joints.csv", "--out", "o.csv"]).code == 0
    assert (work / "o.csv").stat().st_mode & 0o777 == 0o604  # a replaced file keeps its permissions


def test_a_symlink_out_is_written_through(work) -> None:
    (work / "real").mkdir()
    (work / "real" / "o.csv").write_text("old")
    (work / "o.csv").symlink_to(work / "real" / "o.csv")
    assert run(["forward", "--joints", "joints.csv", "--out", "o.csv"]).code == 0
    assert (work / "o.csv").is_symlink()
    assert (work / "real" / "o.csv").read_text().startswith("q1_mm,")


def test_a_named_pipe_out_is_written_through_and_stays_a_pipe(work) -> None:
    os.mkfifo(work / "pipe")
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append((work / "pipe").read_bytes()))
    reader.start()
    result = run(["forward", "--joints", "joints.csv", "--out", "pipe"])
    reader.join(timeout=30)
    assert result.code == 0, result.output
    assert stat.S_ISFIFO(os.stat(work / "pipe").st_mode)
    assert received and received[0].startswith(b"q1_mm,")
    assert not [p for p in os.listdir(work) if p.startswith(".pipe.")]  # no temporary left beside it


def test_dev_null_out_is_written_through_and_stays_a_device(work) -> None:
    result = run(["forward", "--joints", os.devnull, "--out", "o.csv"])
    assert result.code == 2 and "not a regular file" in result.stderr  # an input device is still refused
    assert run(["forward", "--joints", "joints.csv", "--out", os.devnull]).code == 0
    assert stat.S_ISCHR(os.stat(os.devnull).st_mode)


def test_a_device_out_with_side_files_is_refused(work) -> None:
    message = assert_refused(work, ["calibrate", "--data", "rec.csv", "--out", os.devnull], "is a device or pipe; name a regular file")
    assert "null_residuals.csv" in message


@pytest.mark.parametrize("cell", ["1_2", "１２", "٣", "0x10", "1e", "--1", "1,5"])
def test_only_ascii_decimals_are_numbers(tmp_path, cell) -> None:
    (tmp_path / "t.csv").write_text(f'a\n"{cell}"\n')
    with pytest.raises(InputError, match="not a number"):
        read_table(tmp_path / "t.csv", ["a"])


@pytest.mark.parametrize("cell", ["12", "-1.5", "+.5", "1e-3", "2.", " 7 "])
def test_ascii_decimals_are_numbers(tmp_path, cell) -> None:
    (tmp_path / "t.csv").write_text(f"a\n{cell}\n")
    assert read_table(tmp_path / "t.csv", ["a"])[0]["a"][0] == float(cell)


def test_ctrl_c_exits_130_with_one_line(work, monkeypatch) -> None:
    import wrenchcal.recording as recording

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(recording, "write_recording", interrupted)
    line = assert_refused(work, ["simulate-recording", "--plan", "plan.csv", "--out", "r.csv", "--truth-out", "t.json"], "interrupted", code=130)
    assert line == "wrenchcal: interrupted"


@pytest.mark.slow
def test_sigint_in_a_real_process_exits_130(tmp_path) -> None:
    # a shell running this suite in the background starts children with SIGINT ignored (and Python then
    # installs no handler): restore the default, as an interactive terminal has it
    child = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); from wrenchcal.cli import main; main()"
    process = subprocess.Popen([sys.executable, "-c", child, "reproduce", "--quick", "--out", str(tmp_path / "rep")], stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(4.0)
    assert "Aborted" not in assert_signal_unwinds(process, signal.SIGINT, tmp_path, timeout=60)


def test_sigterm_unwinds_like_ctrl_c_and_restores_the_handler(work, monkeypatch) -> None:
    import wrenchcal.recording as recording

    def terminated(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # the handler raises at once, in this (the main) thread
        raise AssertionError("SIGTERM did not stop the command")

    monkeypatch.setattr(recording, "write_recording", terminated)
    before = signal.getsignal(signal.SIGTERM)
    line = assert_refused(work, ["simulate-recording", "--plan", "plan.csv", "--out", "r.csv", "--truth-out", "t.json"], "terminated", code=143)
    assert line == "wrenchcal: terminated"
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_while_outputs_are_put_in_place_waits_for_all_of_them(work, monkeypatch) -> None:
    """No half-committed outputs: the signal is held until every output is in place, then the command ends with 143."""
    import wrenchcal.io as io

    put = io._put_in_place
    calls: list[str] = []

    def put_and_signal(tmp: str, target: str) -> None:
        if not calls:
            os.kill(os.getpid(), signal.SIGTERM)  # held: delivered when the commit ends
        calls.append(target)
        put(tmp, target)

    monkeypatch.setattr(io, "_put_in_place", put_and_signal)
    result = run(["simulate-recording", "--plan", "plan.csv", "--out", "r.csv", "--truth-out", "t.json"])
    assert result.code == 143, result.output
    assert len(calls) == 2, calls
    assert (work / "r.csv").stat().st_size > 0 and json.loads((work / "t.json").read_text())
    assert not [p for p in work.iterdir() if p.name.startswith(".")]


def _children(pid: int) -> list[int]:
    """The pool workers whose parent is ``pid`` (Linux /proc; multiprocessing's resource tracker, which ends on its own, left out)."""
    found = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
            tracker = b"resource_tracker" in (stat_file.parent / "cmdline").read_bytes()
        except OSError:  # the process has ended
            continue
        if int(fields[1]) == pid and not tracker:
            found.append(int(stat_file.parent.name))
    return found


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc to find the worker processes")
def test_sigterm_stops_a_sweep_and_its_workers_and_leaves_no_temporary(tmp_path) -> None:
    args = ["sweep", "--n", "20,40", "--index", "O1", "--monte-carlo", "20", "--workers", "2", "--out", str(tmp_path / "sw")]
    process = subprocess.Popen([sys.executable, "-c", "from wrenchcal.cli import main; main()", *args], stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    workers: list[int] = []
    deadline = time.monotonic() + 60
    while len(workers) < 2 and time.monotonic() < deadline:  # the pool's workers (and the spawn tracker) are up
        time.sleep(0.5)
        workers = _children(process.pid)
    time.sleep(2.0)
    assert_signal_unwinds(process, signal.SIGTERM, tmp_path, timeout=60)
    assert workers and not [pid for pid in workers if _running(pid)]


# -- 7. the error hierarchy -----------------------------------------------------------------------
def test_one_error_hierarchy_with_old_import_paths() -> None:
    assert OldInputError is InputError and OldCalibrationFailed is CalibrationFailed
    assert issubclass(InputError, ValueError) and issubclass(CalibrationFailed, RuntimeError)
    assert all(issubclass(e, WrenchcalError) for e in (InputError, CalibrationFailed, VerdictError))
    assert (InputError.exit_code, CalibrationFailed.exit_code, VerdictError.exit_code) == (2, 3, 4)
    from wrenchcal.checks import check_parameter_vector
    from wrenchcal.params import check_parameter_vector as old

    assert old is check_parameter_vector


def test_a_verdict_error_exits_4(work, monkeypatch) -> None:
    import wrenchcal.cli as cli

    def verdict(*args, **kwargs):
        raise VerdictError("accuracy worse than the limit")

    monkeypatch.setattr(cli, "load_robot_and_params", verdict)
    assert_refused(work, ["forward", "--joints", "joints.csv", "--out", "o.csv"], "wrenchcal: verdict: accuracy worse", code=4)


def test_a_bug_is_not_disguised_as_bad_input(work, monkeypatch) -> None:
    import wrenchcal.cli as cli

    def bug(*args, **kwargs):
        raise ValueError("a bug")

    monkeypatch.setattr(cli, "load_robot_and_params", bug)
    result = CliRunner().invoke(main, ["forward", "--joints", "joints.csv", "--out", "o.csv"])
    assert isinstance(result.exception, ValueError) and not isinstance(result.exception, InputError)
    assert not (work / "o.csv").exists()


def test_recording_messages_say_what_is_wrong() -> None:
    from wrenchcal.recording import Recording

    wrench = np.zeros((90, 6))
    wrench[3:50, 2] = np.nan
    with pytest.raises(ValueError, match=r"wrench must be finite: non-finite values in samples 3, 4, 5") as info:
        Recording(("a",), np.zeros((1, 6)), np.zeros(90, dtype=int), wrench, None, ())
    assert len(str(info.value)) < 200
