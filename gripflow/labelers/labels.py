"""One episode's labels, whatever the task: arrays named as their dataset features, a reason per frame.

:class:`EpisodeLabels` is what a task's labeller returns and what ``gripflow label``
caches on disk (``.npz``, never pickled) so that an interrupted run resumes where it
stopped. :class:`Normaliser` maps plate coordinates to the [0, 1] range over the
enclosure that every task's dataset uses.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["EpisodeLabels", "Normaliser"]


@dataclass(frozen=True)
class Normaliser:
    """Maps plate coordinates (m) and angles to [0, 1] ranges over the enclosure (as GraphDLO's)."""

    x_m: tuple[float, float]
    y_m: tuple[float, float]

    @classmethod
    def from_card(cls, card) -> "Normaliser":
        return cls(tuple(card.workspace.enclosure_x_m), tuple(card.workspace.enclosure_y_m))

    def xy(self, xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, dtype=np.float64)
        return np.stack([(xy[..., 0] - self.x_m[0]) / (self.x_m[1] - self.x_m[0]),
                         (xy[..., 1] - self.y_m[0]) / (self.y_m[1] - self.y_m[0])], axis=-1)

    @staticmethod
    def theta(theta_rad: float) -> float:
        return float(theta_rad % math.pi) / math.pi


@dataclass(frozen=True)
class EpisodeLabels:
    """One episode's labels: ``arrays`` maps feature names to (T, n) arrays; ``reasons`` per frame.

    A frame's reason is empty when its label passed every check, else why it is flagged.
    """

    source: str
    card_name: str
    fps: int
    arrays: dict
    reasons: list

    @property
    def frames(self) -> int:
        return len(self.reasons)

    def save(self, path: str | Path, *, key: str = "") -> None:
        """Write as ``.npz``: plain numeric and string arrays only (nothing that needs unpickling)."""
        np.savez(path, __key=np.array(key), __source=np.array(self.source), __card=np.array(self.card_name),
                 __fps=np.array(self.fps), __reasons=np.array([str(r) for r in self.reasons], dtype=np.str_),
                 **self.arrays)

    @classmethod
    def load(cls, path: str | Path, *, key: str | None = None) -> "EpisodeLabels | None":
        """Read a file written by :meth:`save`; None when it is unreadable, holds objects, or has another ``key``.

        Never unpickles: an ``.npz`` planted with pickled objects is refused, not run.
        """
        try:
            with np.load(path, allow_pickle=False) as d:
                if key is not None and str(d["__key"]) != key:
                    return None
                arrays = {k: d[k] for k in d.files if not k.startswith("__")}
                if any(a.dtype.kind not in "biuf" for a in arrays.values()):
                    return None
                return cls(str(d["__source"]), str(d["__card"]), int(d["__fps"]), arrays,
                           [str(r) for r in d["__reasons"]])
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile):  # any damage: relabel
            return None
