"""Maximum-likelihood calibration of the incident process from incident logs: the log format,
the parameter-free histories, the exact likelihood, the fit with its intervals and
goodness of fit, the run folder's files, and logs simulated by the project's simulator
(docs/calibration.md)."""

from oversight_rl.calibration.fit import Calibration, CalibrationConfig, calibrate
from oversight_rl.calibration.log import IncidentLog, LogFormatError, Stream, read_log, write_log

__all__ = ["Calibration", "CalibrationConfig", "IncidentLog", "LogFormatError", "Stream",
           "calibrate", "read_log", "write_log"]
