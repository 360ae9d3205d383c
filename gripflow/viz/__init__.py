"""Looking at data: Rerun views of episodes, datasets and predictions, and dataset statistics plots.

``gripflow.viz.rerun_view.view`` (needs rerun-sdk) and ``gripflow.viz.rope.stats``
(needs matplotlib) are imported on use; this package imports neither.
"""
