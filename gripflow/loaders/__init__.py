"""PyTorch datasets over LeRobot v3.0 datasets (ours or anyone's with equivalent features)."""

from gripflow.loaders.graphdlo import GraphDLODataset, GraphDLOFeatures, collate_batches

__all__ = sorted(["GraphDLODataset", "GraphDLOFeatures", "collate_batches"])
