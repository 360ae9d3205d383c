"""The exception tree of gripflow.

Every error gripflow raises on purpose derives from :class:`GripflowError`, so a
caller (or the CLI) can catch user mistakes and data problems in one place and
leave programming errors (``TypeError``, ``ValueError`` from bad arguments) alone.

::

    GripflowError
    ├── CardError        a dataset card that does not load or validate
    ├── EpisodeError     an episode file that cannot be read (torn, foreign, corrupt)
    ├── OutputError      an output location that cannot be written
    └── CollectError     a collection run that cannot start or continue
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CardError", "CollectError", "EpisodeError", "GripflowError", "OutputError"]


class GripflowError(Exception):
    """Root of every error gripflow raises on purpose."""


class CardError(GripflowError):
    """A dataset card that cannot be loaded; lists every problem at once.

    Parameters
    ----------
    source : str
        The card file (or card name) the problems were found in.
    problems : list of str
        One line per problem, each naming the field and the fix.
    """

    def __init__(self, source: str, problems: list[str]):
        self.source = str(source)
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        n = len(self.problems)
        super().__init__(f"{self.source}: {n} problem{'s' if n != 1 else ''} in card:\n{lines}")


class EpisodeError(GripflowError):
    """An episode file that cannot be read as a gripflow episode."""

    def __init__(self, path: str | Path, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


class OutputError(GripflowError):
    """An output location that cannot be written (not writable, full, exists)."""


class CollectError(GripflowError):
    """A collection run that cannot start or continue."""
