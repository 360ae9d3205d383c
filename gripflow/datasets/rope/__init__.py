"""The rope task's on-disk formats: its LeRobot dataset schema (:mod:`gripflow.datasets.rope.schema`)."""
