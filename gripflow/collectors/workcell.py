"""The workcell interface every simulated (or replayed) cell implements.

A workcell turns ``(card, seed, episode_index)`` into a stream of
:class:`SimFrame` records; :func:`gripflow.collectors.record.record_episode`
encodes and writes them. Rope, calibration, push and grasp cells differ only
in what they simulate and which ``sim`` truth they name.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from gripflow.collectors.imaging import TiledImage
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card_specs import OTHER_CAMERAS, Card
from gripflow.datasets.frames import GripperCommand, GripperState

__all__ = ["SimFrame", "Workcell", "episode_rng"]


@dataclass(frozen=True)
class SimFrame:
    """One simulated frame before encoding.

    Attributes
    ----------
    image : (H, W, 3) uint8 ndarray or TiledImage
        The base-camera frame; a :class:`~gripflow.collectors.imaging.TiledImage` (a noisy
        background plus the tiles drawn on) is encoded tile by tile. :attr:`image_bgr` is the array.
    gripper : GripperState
    command : GripperCommand or None
    sim : mapping of str to array
        Truth written to ``/sim/<name>``.
    annotations_px : mapping of str to (N, 2) array
        Truth point sets also drawn as image annotations.
    violation : str
        Empty, or why this frame breaks physical validity (ends the episode).
    images : mapping of str to array or TiledImage
        The other cameras' frames by name (:attr:`Workcell.cameras`): colour frames as the base
        image; depth frames as (H, W) uint16 millimetres.
    """

    image: np.ndarray | TiledImage
    gripper: GripperState
    command: GripperCommand | None
    sim: Mapping[str, np.ndarray]
    annotations_px: Mapping[str, np.ndarray] = field(default_factory=dict)
    violation: str = ""
    images: Mapping[str, np.ndarray | TiledImage] = field(default_factory=dict)

    @property
    def image_bgr(self) -> np.ndarray:
        """The frame as an (H, W, 3) uint8 array."""
        return self.image.to_array() if isinstance(self.image, TiledImage) else self.image


def episode_rng(seed: int, episode_index: int, stream: int = 0) -> np.random.Generator:
    """The generator for one episode: the same (seed, index, stream) always gives the same numbers."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(episode_index), int(stream)]))


class Workcell(ABC):
    """A cell that simulates one episode.

    Subclasses set :attr:`name` and implement :meth:`frames`; they add their
    time to ``timings["physics"]`` and ``timings["render"]`` (seconds).
    """

    name: str = ""

    def __init__(self, card: Card, seed: int, episode_index: int):
        self.card, self.seed, self.episode_index = card, int(seed), int(episode_index)
        self.camera = CameraModel.from_spec(card.camera)
        #: the other cameras the card describes, by name: "top" (colour) and "depth" (16-bit millimetres)
        self.cameras = {name: CameraModel.from_spec(getattr(card, table)) for name, table in OTHER_CAMERAS.items()
                        if getattr(card, table) is not None}
        self.timings = {"physics": 0.0, "render": 0.0}

    @abstractmethod
    def frames(self) -> Iterator[SimFrame]:
        """Simulate the episode, yielding frames in order."""

    def close(self) -> None:
        """Free simulator resources."""

    def _clock(self, key: str, start: float) -> float:
        now = time.perf_counter()
        self.timings[key] += now - start
        return now

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
