"""On-disk formats and dataset cards: cards, the camera model, MCAP episodes, manifests."""

from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card import card_digest, card_from_dict, card_to_dict, known_cards, load_card
from gripflow.datasets.card_specs import Card
from gripflow.datasets.episode_reader import EpisodeReader, open_episode, read_episode
from gripflow.datasets.episode_writer import EpisodeWriter
from gripflow.datasets.image_folder import images_to_episode
from gripflow.datasets.frames import EpisodeHeader, EpisodeSummary, Frame, GripperCommand, GripperState, Image
from gripflow.datasets.manifest import Manifest, load_manifest

__all__ = sorted([
    "CameraModel", "Card", "EpisodeHeader", "EpisodeReader", "EpisodeSummary", "EpisodeWriter", "Frame",
    "GripperCommand", "GripperState", "Image", "Manifest", "card_digest", "card_from_dict", "card_to_dict",
    "images_to_episode", "known_cards", "load_card", "load_manifest", "open_episode", "read_episode",
])
