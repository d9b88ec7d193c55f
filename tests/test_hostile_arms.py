"""Hostile inputs from real arms: URDFs, robot files and logs that broke wrenchcal once.

Each test names the failure it pins (found by driving the CLI on the URDFs of
``example-robot-data`` and on awkward, well-formed robot files).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from wrenchcal.calibrate import CalibrateSettings, select_parameters
from wrenchcal.cli import main
from wrenchcal.robots import get_robot

#: A 6-joint arm laid out like the xArm7's URDF: joint 2's origin is written
#: ``rpy="-1.5708 0 0"`` (π/2 rounded to 5 digits), so its frame's y axis is
#: vertical up to 3.7e-6 rad. Its error rotation ``j2_ry`` is then a heading
#: rotation plus 3.7e-6 of ``j2_rz``: the same direction, 2.7e5 times weaker.
XARM_LIKE_URDF = """<?xml version="1.0"?>
<robot name="xarm_like">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/><link name="l5"/><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.267" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0" rpy="-1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-2.0" upper="2.0"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.05 -0.3 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.08 0 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1"/></joint>
  <joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="0 -0.35 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1"/></joint>
  <joint name="j6" type="revolute"><parent link="l5"/><child link="tool"/>
    <origin xyz="0.07 0 0" rpy="-1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1"/></joint>
</robot>
"""

ROBOT_TOML = """[robot]
name = "xarm_like"
urdf = "arm.urdf"
sensor_link = "tool"
[tool]
mass_kg = 1.2
cog_mm = [0, 0, 60]
"""


def _robot_file(folder: Path, urdf: str = XARM_LIKE_URDF, toml: str = ROBOT_TOML) -> Path:
    (folder / "arm.urdf").write_text(urdf)
    path = folder / "arm.toml"
    path.write_text(toml)
    return path


def test_rounded_half_pi_keeps_the_strong_one_of_two_equivalent_rotations(tmp_path) -> None:
    """xArm7 URDF (rpy 1.5708): the fit kept j2_ry, 2.7e5 times weaker than its twin j2_rz, and drove it to -45000°.

    On an exact tie of the scaled analysis (the two columns are parallel) the
    parameter kept must be the one the wrench sees best: otherwise a 0.01° tilt
    is written as a huge heading rotation, with a standard error of degrees and
    positions that move by centimetres.
    """
    robot = get_robot(str(_robot_file(tmp_path)))
    names = robot.params.names
    free = {names[k] for k in select_parameters(robot, CalibrateSettings(reference_pool=500), "all", explain=False).free if k < len(names)}
    assert "j2_ry" not in free
    assert len(free) == 18  # the rank: 12 rotations + 2 sensor tilts + CoG + mass


@pytest.mark.slow
def test_rounded_half_pi_arm_calibrates_to_small_angles(tmp_path) -> None:
    """The whole loop on that arm: every identified angle stays near the simulated truth (it was -45000°).

    The simulated robot has errors on every parameter (its tolerances, 0.1°) and the
    MAP fit shares a combination the wrench sees only as a sum among its members, so
    an angle may differ from its own truth by a few tenths of a degree, never more.
    """
    robot_file = _robot_file(tmp_path)
    runner = CliRunner()
    for args in (
        ["plan", "--n", "30", "--pool-size", "2000", "--seed", "1", "--out", str(tmp_path / "plan.csv")],
        ["simulate-recording", "--plan", str(tmp_path / "plan.csv"), "--out", str(tmp_path / "rec.csv"), "--truth-out", str(tmp_path / "truth.json"), "--seed", "2"],
        ["calibrate", "--data", str(tmp_path / "rec.csv"), "--out", str(tmp_path / "cal.json")],
    ):
        result = runner.invoke(main, [*args, "--robot", str(robot_file)])
        assert result.exit_code == 0, result.output
    calibrated = json.loads((tmp_path / "cal.json").read_text())
    truth = json.loads((tmp_path / "truth.json").read_text())["parameters"]
    for name in calibrated["calibration"]["identified"]:
        if name.endswith("_deg"):
            assert abs(calibrated["parameters"][name] - truth[name]) < 1.0, name


def test_still_refuses_the_robots_own_joint_names_out_of_order(tmp_path) -> None:
    """`still --joint-columns` listed in the log's order: the robot's own names, shuffled, were read by position (poses 100° off)."""
    robot_file = _robot_file(tmp_path)
    names = [f"j{k}" for k in range(1, 7)]
    t = [0.01 * k for k in range(300)]
    (tmp_path / "joints.csv").write_text("t," + ",".join(names[::-1]) + "\r\n" + "".join(f"{x:.2f}" + ",0.1" * 6 + "\r\n" for x in t))
    (tmp_path / "wrench.csv").write_text("t,Fx_N,Fy_N,Fz_N,Tx_Nm,Ty_Nm,Tz_Nm\n" + "".join(f"{x:.2f},0,0,-11.8,0,0,0\n" for x in t))
    args = ["still", "--robot", str(robot_file), "--joints", str(tmp_path / "joints.csv"), "--wrench", str(tmp_path / "wrench.csv"), "--out", str(tmp_path / "rec.csv")]
    result = CliRunner().invoke(main, [*args, "--joint-columns", ",".join(names[::-1])])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "another order" in lines[0] and "j1, j2, j3, j4, j5, j6" in lines[0]
    assert not (tmp_path / "rec.csv").exists()
    result = CliRunner().invoke(main, [*args, "--joint-columns", ",".join(names)])
    assert result.exit_code == 0, result.output
