"""Automatic labellers: raw recordings in, labels out (calibration, rope nodes, quality flags)."""

from gripflow.labelers.calibration.lookup import Calibration, CalibrationError, Lookup, build_calibration, load_calibration
from gripflow.labelers.calibration.cube import CubeDetection, CubeParams, find_cube

__all__ = sorted(["Calibration", "CalibrationError", "CubeDetection", "CubeParams", "Lookup", "build_calibration",
                  "find_cube", "load_calibration"])
