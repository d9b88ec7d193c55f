"""Robot models behind the :class:`~wrenchcal.robots.base.Robot` interface."""

from __future__ import annotations

from wrenchcal.robots.base import ForwardResult, JacobianResult, JointSpec, Robot
from wrenchcal.robots.medrue import MedRUE

#: Robots known to the command line, by name.
ROBOTS: dict[str, type[Robot]] = {"medrue": MedRUE}


def get_robot(name: str) -> Robot:
    """A robot model by name, e.g. ``"medrue"``.

    Raises
    ------
    ValueError
        For an unknown name, listing the known ones.
    """
    try:
        return ROBOTS[name]()
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; known: {', '.join(sorted(ROBOTS))}") from None


__all__ = ["ROBOTS", "ForwardResult", "JacobianResult", "JointSpec", "MedRUE", "Robot", "get_robot"]
