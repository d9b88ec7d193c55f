"""wrenchcal: kinematic calibration from the gravity wrench of a robot's own F/T sensor.

The Python API (README, "Python API"): every entry point the command line uses,
importable from here. The names load their modules on first use, so
``import wrenchcal`` stays cheap (the command line's start-up time).

========================  ====================================================
name                      what it is
========================  ====================================================
``get_robot``             a robot by name (``medrue``, ``ur5e``, ``panda``) or robot file
``make_plan``             DETMAX choice of configurations to visit, ordered (``PlanResult``)
``simulate_plan``         a realistic recording of a plan by a simulated robot
``simulate_recording``    the same at the level of a :class:`RecordingModel` and a generator
``read_recording``        a recorded-data CSV (``write_recording`` the other way)
``calibrate_recording``   select → fit → predicted accuracy → parameter file (``RecordingCalibration``)
``prepare``               a recording averaged per configuration, spikes dropped (for ``wrenchcal.calibrate.calibrate``)
``validate_recording``    wrench residuals on held-out data, before and after (``ValidationResult``)
``ForwardResult``         what ``robot.forward(q, p)`` returns (position, rotation, wrench, valid)
``read_parameters``       a parameter file (``write_parameters``, ``read_sensor_bias``)
errors                    ``WrenchcalError``, ``InputError``, ``CalibrationFailed``, ``VerdictError``
========================  ====================================================

Every result object has ``status``, ``success``, ``message`` and ``as_dict()``.
(``wrenchcal.calibrate`` is the module; its function ``calibrate``, the fit alone
on prepared data, is ``wrenchcal.calibrate.calibrate``.)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name → the module that defines it.
_EXPORTS: dict[str, str] = {
    "get_robot": "wrenchcal.robots",
    "Robot": "wrenchcal.robots.base",
    "ForwardResult": "wrenchcal.robots.base",
    "make_plan": "wrenchcal.plan",
    "PlanResult": "wrenchcal.plan",
    "simulate_plan": "wrenchcal.simulate",
    "simulate_recording": "wrenchcal.simulate",
    "SimulatedRecording": "wrenchcal.simulate",
    "RecordingModel": "wrenchcal.simulate",
    "Recording": "wrenchcal.recording",
    "read_recording": "wrenchcal.recording",
    "write_recording": "wrenchcal.recording",
    "calibrate_recording": "wrenchcal.calibrate",
    "RecordingCalibration": "wrenchcal.calibrate",
    "prepare": "wrenchcal.calibrate",
    "CalibrateSettings": "wrenchcal.calibrate",
    "CalibrationOutcome": "wrenchcal.calibrate",
    "validate_recording": "wrenchcal.validate",
    "ValidationResult": "wrenchcal.validate",
    "read_parameters": "wrenchcal.io",
    "write_parameters": "wrenchcal.io",
    "read_sensor_bias": "wrenchcal.io",
    "WrenchcalError": "wrenchcal.errors",
    "InputError": "wrenchcal.errors",
    "CalibrationFailed": "wrenchcal.errors",
    "VerdictError": "wrenchcal.errors",
}

__all__ = [
    "__version__",
    "get_robot",
    "Robot",
    "ForwardResult",
    "make_plan",
    "PlanResult",
    "simulate_plan",
    "simulate_recording",
    "SimulatedRecording",
    "RecordingModel",
    "Recording",
    "read_recording",
    "write_recording",
    "calibrate_recording",
    "RecordingCalibration",
    "prepare",
    "CalibrateSettings",
    "CalibrationOutcome",
    "validate_recording",
    "ValidationResult",
    "read_parameters",
    "write_parameters",
    "read_sensor_bias",
    "WrenchcalError",
    "InputError",
    "CalibrationFailed",
    "VerdictError",
]

if TYPE_CHECKING:
    from wrenchcal.calibrate import CalibrateSettings, CalibrationOutcome, RecordingCalibration, calibrate_recording, prepare
    from wrenchcal.errors import CalibrationFailed, InputError, VerdictError, WrenchcalError
    from wrenchcal.io import read_parameters, read_sensor_bias, write_parameters
    from wrenchcal.plan import PlanResult, make_plan
    from wrenchcal.recording import Recording, read_recording, write_recording
    from wrenchcal.robots import get_robot
    from wrenchcal.robots.base import ForwardResult, Robot
    from wrenchcal.simulate import RecordingModel, SimulatedRecording, simulate_plan, simulate_recording
    from wrenchcal.validate import ValidationResult, validate_recording


def __getattr__(name: str) -> Any:
    """Load a public name's module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'wrenchcal' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
