"""wrenchcal: kinematic calibration from the gravity wrench of a robot's own F/T sensor."""

__version__ = "0.1.0"
