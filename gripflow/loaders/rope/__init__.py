"""The rope task's training windows: :class:`~gripflow.loaders.rope.windows.GraphDLODataset`."""
