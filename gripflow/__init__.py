"""gripflow: robot interaction data, collected, labelled, loaded and viewed."""

__version__ = "0.1.0"
