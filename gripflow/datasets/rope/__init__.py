"""The rope task's on-disk pieces: its card sections (:mod:`~gripflow.datasets.rope.card`) and its
LeRobot dataset schema (:mod:`~gripflow.datasets.rope.schema`)."""
