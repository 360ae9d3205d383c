"""What a task's labeller brings to ``gripflow label``, and how the run finds it by the episodes' kind.

Each task that is labelled has ``gripflow/labelers/<kind>/`` whose ``LABELLER``
names a :class:`Labeller` subclass as ``"module:Class"`` (loaded on first use).
A task whose truth is its label (calibration) has none: its registry entry
(:data:`gripflow.datasets.tasks.TASKS`) names the command that uses its episodes instead.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path

from gripflow.datasets.lerobot import Feature
from gripflow.datasets.tasks import plugin, resolve, task
from gripflow.errors import EpisodeError
from gripflow.labelers.labels import EpisodeLabels

__all__ = ["Labeller", "frames_with_images", "labeller_for", "warm_up_all"]


class Labeller(ABC):
    """One task's labeller: episodes in, :class:`EpisodeLabels` out, and what its dataset is made of.

    Subclasses set :attr:`kind`, :attr:`version` (bumped when the same inputs give other labels:
    cached labels of another version are relabelled), :attr:`video` (the base camera's feature),
    :attr:`needs_calibration` and :attr:`rows_are_frames` (False where an episode's rows are not its
    frames, as a grasp scene's one frame gives a row per grasp: the labeller then hands ``images``
    one image per row).
    """

    kind: str = ""
    version: str = ""
    video: str = ""
    needs_calibration: bool = True
    rows_are_frames: bool = True
    rows_name: str = "frames"  # what the command's summary calls the dataset's rows

    @abstractmethod
    def options(self, card) -> object:
        """The labeller's settings for episodes of ``card``; their ``repr`` goes into the cache key."""

    @abstractmethod
    def label(self, path: str | Path, calibration, images=None) -> EpisodeLabels:
        """Label one episode file (``calibration`` is None when :attr:`needs_calibration` is false).

        ``images``, when given, is called with every frame's decoded base image, in order, as
        (H, W, 3) uint8 BGR, or None where the image cannot be decoded: the run encodes the
        episode's video from them, so each image is decoded once.
        """

    @abstractmethod
    def features(self, labelled: list[EpisodeLabels], camera) -> dict[str, Feature]:
        """The dataset's features for these episodes' labels (``camera``: the base camera model)."""

    def task_text(self, labels: EpisodeLabels) -> str:
        """The LeRobot task string of one episode."""
        return f"{self.kind} ({labels.card_name})"

    def summarise(self, labelled: list[EpisodeLabels]) -> dict:
        """Task-specific figures of a finished run (plain data, kept in the dataset's provenance)."""
        return {}

    def describe(self, details: dict) -> list[str]:
        """Lines for the command's summary from :meth:`summarise`'s figures."""
        return []

    def provenance(self, card) -> dict:
        """Extra keys of ``meta/gripflow.json`` (units, normalisation) for a dataset of ``card``."""
        return {}

    def warm_up(self) -> None:
        """Compile the labeller's kernels once, in the parent, before the workers start."""

    def kernels_cached(self) -> bool:
        """Whether :meth:`warm_up` will be quick (nothing to compile)."""
        return True


def frames_with_images(episode, images=None):
    """Each frame of an open episode with its base image decoded once: ``(frame, image, error)``.

    ``image`` is (H, W, 3) uint8 BGR, or None with ``error`` saying why ("unreadable image (...)");
    ``images``, :meth:`Labeller.label`'s callback, hears every image (or None) in order.
    """
    for frame in episode.frames():
        try:
            image, error = frame.image.decode(), ""
        except ValueError as exc:
            image, error = None, f"unreadable image ({exc})"
        if images is not None:
            images(image)
        yield frame, image, error


def labeller_for(kind: str, *, where: str | Path = "") -> Labeller:
    """The labeller of task ``kind``.

    Raises
    ------
    EpisodeError
        When the task has no labeller (naming what uses its episodes instead) or is unknown.
    """
    t = task(kind, where=str(where))
    target = plugin("labelers", kind, "LABELLER")
    if target is None and not t.labels:
        raise EpisodeError(where or kind, f"{kind} episodes have no labeller yet; they can be collected, viewed "
                                          "(`gripflow view`) and read with their simulator truth")
    if target is None:
        instead = f"; use `gripflow {t.labels}` on them" if t.labels != "label" else ""
        raise EpisodeError(where or kind, f"{kind} episodes have no labeller (the simulator's truth is their "
                                          f"label){instead}")
    return resolve(target)()


def warm_up_all() -> list[str]:
    """Compile every task's labelling kernels (``make venv`` does, once per installation); returns the kinds."""
    from gripflow.datasets.tasks import TASKS

    done = []
    for kind, t in TASKS.items():
        if t.labels == "label":
            labeller_for(kind).warm_up()
            done.append(kind)
    return done
