import importlib

import gripflow
import gripflow.datasets

MODULES = ("gripflow", "gripflow.datasets", "gripflow.loaders", "gripflow.labelers", "gripflow.models.rope.graphdlo",
           "gripflow.models.rope.baselines", "gripflow.models.rope.train", "gripflow.models.rope.evaluate", "gripflow.viz.rope.stats",
           "gripflow.viz.rerun_view", "gripflow.viz.sources", "gripflow.labelers.rope.centreline", "gripflow.labelers.rope.world")


def test_all_is_sorted_and_importable():
    for name in MODULES:
        module = importlib.import_module(name)
        assert list(module.__all__) == sorted(module.__all__), name
        for attr in module.__all__:
            assert hasattr(module, attr), f"{name}.{attr}"


def test_one_error_root():
    for name in ("CardError", "CollectError", "EpisodeError", "OutputError"):
        assert issubclass(getattr(gripflow, name), gripflow.GripflowError)
    from gripflow.loaders import DatasetError
    from gripflow.models.rope.graphdlo import CheckpointError
    from gripflow.viz.sources import ViewError

    for error in (DatasetError, CheckpointError, ViewError):
        assert issubclass(error, gripflow.GripflowError)
