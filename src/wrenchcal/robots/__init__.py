"""Robot models behind the :class:`~wrenchcal.robots.base.Robot` interface.

Built-in robots: ``medrue`` (the paper's hybrid robot), ``ur5e`` and ``panda``
(robot files shipped in this package). Any other arm is a robot file
(:mod:`wrenchcal.robots.robotfile`) naming a URDF or a DH table.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from wrenchcal.robots.base import ForwardResult, GravityRobot, JacobianResult, JointSpec, Robot
from wrenchcal.robots.medrue import MedRUE
from wrenchcal.robots.serial import SerialArm

#: Built-in robots shipped as robot files in this package.
BUILTIN_FILES: tuple[str, ...] = ("ur5e", "panda")
#: Names known to the command line.
BUILTIN_ROBOTS: tuple[str, ...] = ("medrue",) + BUILTIN_FILES


def get_robot(name_or_file: str) -> Robot:
    """A robot model: a built-in name (``medrue``, ``ur5e``, ``panda``) or a robot file.

    Raises
    ------
    wrenchcal.io.InputError
        For an unknown name or a bad robot file (one line naming the file and key).
    """
    from wrenchcal.robots.robotfile import load_robot_file

    if name_or_file == "medrue":
        return MedRUE()
    if name_or_file in BUILTIN_FILES:
        with resources.as_file(resources.files("wrenchcal.robots").joinpath(f"{name_or_file}.toml")) as path:
            return load_robot_file(path, name=name_or_file)
    path = Path(name_or_file)
    if path.suffix.lower() != ".toml" and not path.exists():
        from wrenchcal.io import InputError

        raise InputError(f"unknown robot {name_or_file!r}: give a built-in name ({', '.join(BUILTIN_ROBOTS)}) or a robot file (.toml)")
    return load_robot_file(path)


__all__ = ["BUILTIN_ROBOTS", "ForwardResult", "GravityRobot", "JacobianResult", "JointSpec", "MedRUE", "Robot", "SerialArm", "get_robot"]
