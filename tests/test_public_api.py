import gripflow
import gripflow.datasets


def test_all_is_sorted_and_importable():
    for module in (gripflow, gripflow.datasets):
        assert list(module.__all__) == sorted(module.__all__)
        for name in module.__all__:
            assert hasattr(module, name), name


def test_one_error_root():
    for name in ("CardError", "CollectError", "EpisodeError", "OutputError"):
        assert issubclass(getattr(gripflow, name), gripflow.GripflowError)
