"""gripflow: robot interaction data, collected, labelled, loaded and viewed.

The public surface of the formats lives in :mod:`gripflow.datasets`; the
simulated workcells and the collection runner in :mod:`gripflow.collectors`.
"""

__version__ = "0.1.0"

from gripflow.errors import CardError, CollectError, EpisodeError, GripflowError, OutputError  # noqa: E402

__all__ = sorted(["CardError", "CollectError", "EpisodeError", "GripflowError", "OutputError", "__version__"])
