"""The push task's on-disk pieces: its card sections (:mod:`~gripflow.datasets.push.card`)."""
