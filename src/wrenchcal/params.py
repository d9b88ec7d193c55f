"""Parameter registries: names, groups, kinds, nominal values and units.

A robot's kinematic and inertial parameters form one flat vector ``p`` of shape
``(P,)`` in SI units (m, rad, kg). Files and the terminal use mm, deg and kg; the
conversion happens only through :class:`ParameterSpec` (``to_file_units`` /
``from_file_units``), whose keys carry the unit as a suffix (``A1y_mm``,
``alpha0_deg``, ``m_kg``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Mapping

import numpy as np
from numpy.typing import NDArray

from wrenchcal.checks import check_parameter_vector, is_finite_number  # noqa: F401  (check_parameter_vector: old import path)

Kind = Literal["length", "angle", "mass"]

#: Unit suffix used in files for each kind of parameter.
FILE_UNIT: dict[str, str] = {"length": "mm", "angle": "deg", "mass": "kg"}

#: Factor from the file unit to SI for each kind (mm -> m, deg -> rad, kg -> kg).
TO_SI: dict[str, float] = {"length": 1e-3, "angle": math.pi / 180.0, "mass": 1.0}


@dataclass(frozen=True)
class Parameter:
    """One scalar parameter of a robot model.

    Attributes
    ----------
    name : str
        Identifier without unit, e.g. ``"A1y"``.
    group : str
        Human-readable group, e.g. ``"five-bar 1"``.
    kind : {"length", "angle", "mass"}
        Physical kind; fixes the file unit (mm, deg, kg).
    nominal : float
        Nominal value in SI units (m, rad, kg).
    """

    name: str
    group: str
    kind: Kind
    nominal: float

    @property
    def file_key(self) -> str:
        """Key of this parameter in parameter files, e.g. ``"A1y_mm"``."""
        return f"{self.name}_{FILE_UNIT[self.kind]}"


class ParameterSpec:
    """Ordered registry of a robot's parameters.

    Parameters
    ----------
    parameters : sequence of Parameter
        The parameters, in the order of the flat vector ``p``.
    """

    def __init__(self, parameters: list[Parameter]) -> None:
        names = [prm.name for prm in parameters]
        if len(set(names)) != len(names):
            raise ValueError("parameter names must be unique")
        self.parameters: tuple[Parameter, ...] = tuple(parameters)
        self.names: tuple[str, ...] = tuple(names)
        self.index: dict[str, int] = {name: i for i, name in enumerate(names)}
        self.kinds: tuple[str, ...] = tuple(prm.kind for prm in parameters)
        self.groups: tuple[str, ...] = tuple(prm.group for prm in parameters)
        self.file_keys: tuple[str, ...] = tuple(prm.file_key for prm in parameters)
        self.nominal: NDArray[np.float64] = np.array([prm.nominal for prm in parameters])
        self.nominal.setflags(write=False)
        self._to_si = np.array([TO_SI[kind] for kind in self.kinds])

    def __len__(self) -> int:
        return len(self.parameters)

    def indices(self, names: list[str] | tuple[str, ...]) -> NDArray[np.intp]:
        """Indices of the named parameters in ``p``; unknown names raise ``ValueError``."""
        unknown = [name for name in names if name not in self.index]
        if unknown:
            raise ValueError(f"unknown parameter name(s): {', '.join(unknown)}")
        return np.array([self.index[name] for name in names], dtype=np.intp)

    def si_to_file_factor(self) -> NDArray[np.float64]:
        """Per-parameter factor from SI to file units, shape ``(P,)``."""
        return 1.0 / self._to_si

    def to_file_units(self, p: NDArray[np.float64]) -> dict[str, float]:
        """Map an SI vector ``p`` of shape ``(P,)`` to ``{file_key: value}`` in mm/deg/kg."""
        p = check_parameter_vector(p, len(self))
        return {key: float(v / f) for key, v, f in zip(self.file_keys, p, self._to_si)}

    def from_file_units(self, values: Mapping[str, object], source: str = "parameters") -> NDArray[np.float64]:
        """Read ``{file_key: value}`` (mm/deg/kg) into an SI vector of shape ``(P,)``.

        Every key must be present, known and finite, and every mass positive.

        Raises
        ------
        ValueError
            Naming the unknown, missing or non-finite keys, or the masses that are not positive.
        """
        unknown = sorted(set(values) - set(self.file_keys))
        if unknown:
            raise ValueError(f"{source}: unknown key(s): {', '.join(unknown)}")
        missing = [key for key in self.file_keys if key not in values]
        if missing:
            raise ValueError(f"{source}: missing key(s): {', '.join(missing)}")
        bad = []
        out = np.empty(len(self))
        for i, key in enumerate(self.file_keys):
            value = values[key]
            if not is_finite_number(value):
                bad.append(key)
                continue
            out[i] = float(value) * self._to_si[i]
        if bad:
            raise ValueError(f"{source}: non-finite or non-numeric value for key(s): {', '.join(bad)}")
        massless = [f"{key} = {values[key]}" for i, key in enumerate(self.file_keys) if self.kinds[i] == "mass" and out[i] <= 0.0]
        if massless:
            raise ValueError(f"{source}: a mass must be positive: {', '.join(massless)}")
        return out
