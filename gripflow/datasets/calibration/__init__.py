"""The calibration task's on-disk pieces: its card section (:mod:`gripflow.datasets.calibration.card`).

Its output, the calibration file, is :mod:`gripflow.datasets.calibration_file`.
"""
