"""An episode's frames labelled in order, and each streak of flagged frames read again backwards.

A frame is labelled with the previous frame's label (:func:`~gripflow.labelers.rope.nodes.label_frame`
follows a passing one onto the new mask). After a streak of flagged frames, the first frame that passes
again was labelled from scratch, and nothing followed it into the streak. Between two frames the rope
moves as far either way in time, so that passing label is followed back into the streak, one frame at a
time, as long as each frame passes: the streak's last frames are read as the first frame after them.

Only frames flagged for a crossing the reading from scratch could not resolve are read again: an
unresolvable or ambiguous crossing, a length that says the crossing was read wrong, a node too far from
the last passing label. Following slides each point across the rope it was on and never guesses at a
crossing. A frame flagged for an end (hidden, touching, ambiguous, no free end) or an overlap is not: the
mask does not show where that end is, and a followed centreline would end where the mask does. The walk
back stops at the first frame that is not read again, or that does not pass.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gripflow.labelers.rope.nodes import RopeLabel, RopeParams, anchor_of, label_frame

__all__ = ["MAX_STREAK", "REREAD_REASONS", "SequenceLabeller"]

#: Reasons (their start) of the flagged frames that are read again from the frame after them.
REREAD_REASONS = ("unresolvable crossing", "ambiguous crossing", "world length", "a node moved")
MAX_STREAK = 64  # the flagged frames kept (their images) before a passing one: the last of a longer streak


class SequenceLabeller:
    """Label an episode's frames in order, reading each streak of flagged frames again backwards.

    Parameters
    ----------
    params : RopeParams
    calibration : optional
        As for :func:`~gripflow.labelers.rope.nodes.label_frame`.
    check : callable(label, prev) -> (label, extra), optional
        Applied to each new label (``prev``: the label it followed): it may flag it (a label whose nodes
        leave the calibrated region, say) and returns what the caller keeps beside it (``extra``).
    max_streak : int
        How many flagged frames' images are kept until a frame passes.

    Each :meth:`push` returns ``(index, label, extra)`` for the frame pushed, then for every earlier frame
    whose label it changed (the streak's frames read again, latest first). A caller keeps the last it
    heard for each index.
    """

    def __init__(self, params: RopeParams, calibration=None, *, check: Callable | None = None,
                 max_streak: int = MAX_STREAK):
        self.params, self.calibration = params, calibration
        self.check = check or (lambda label, prev: (label, None))
        self.max_streak = int(max_streak)
        self.prev: RopeLabel | None = None
        self.streak: list[tuple[int, np.ndarray | None, RopeLabel]] = []
        self.count = 0

    def push(self, image: np.ndarray | None, unreadable: str = "") -> list[tuple[int, RopeLabel, object]]:
        """Label the next frame's ``image`` (BGR uint8); None, with ``unreadable`` (why), for a frame without one.

        An image that :func:`~gripflow.labelers.rope.nodes.label_frame` refuses (a ValueError) is flagged
        "unreadable image (...)" as a frame without one. A frame without an image is never read again, so
        the walk back stops there. An error from ``check`` leaves the labeller as it was.
        """
        if image is not None:
            try:
                label = label_frame(image, self.params, prev=self.prev, calibration=self.calibration)
            except ValueError as exc:
                image, unreadable = None, f"unreadable image ({exc})"
        if image is None:
            anchor, age = anchor_of(self.prev)  # the last passing label still checks the frames after this one
            label = RopeLabel(np.full((self.params.n_nodes, 2), np.nan), 0.0, False, unreadable or "no image", None,
                              0, anchor_nodes_px=anchor, anchor_age=age)
        label, extra = self.check(label, self.prev)
        index, self.count, self.prev = self.count, self.count + 1, label
        out = [(index, label, extra)]
        if not label.ok:
            if image is not None and self.max_streak > 0:
                self.streak = (self.streak + [(index, image, label)])[-self.max_streak:]
            else:
                self.streak = []  # a frame that cannot be read again ends the walk back here
            return out
        streak, self.streak, after = self.streak, [], label
        for k, img, old in reversed(streak):
            if not old.reason.startswith(REREAD_REASONS):  # (the streak is contiguous: a gap empties it)
                break
            again, extra = self.check(label_frame(img, self.params, prev=after, calibration=self.calibration), after)
            if not again.ok:
                break
            out.append((k, again, extra))
            after = again
        return out
