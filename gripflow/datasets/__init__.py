"""On-disk formats and dataset cards: cards, the camera model, MCAP episodes, manifests.

The names below load their module on first use, so that importing one light
submodule (the task registry, a schema) does not import the MCAP and numpy stack.
"""

from importlib import import_module

_WHERE = {
    "CameraModel": "camera", "Card": "card_specs", "EpisodeHeader": "frames", "EpisodeReader": "episode_reader",
    "EpisodeSummary": "frames", "EpisodeWriter": "episode_writer", "Frame": "frames", "GripperCommand": "frames",
    "GripperState": "frames", "Image": "frames", "Manifest": "manifest", "card_digest": "card",
    "card_from_dict": "card", "card_to_dict": "card", "images_to_episode": "image_folder", "known_cards": "card",
    "load_card": "card", "load_manifest": "manifest", "open_episode": "episode_reader",
    "read_episode": "episode_reader",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(import_module(f"gripflow.datasets.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gripflow.datasets' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
