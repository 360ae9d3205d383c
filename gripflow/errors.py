"""The exception tree of gripflow: every exception class gripflow defines lives here.

Every error gripflow raises on purpose derives from :class:`GripflowError`, so a
caller (or the CLI) can catch user mistakes and data problems in one place and
leave programming errors (``TypeError``, ``ValueError`` from bad arguments) alone.
Each message is one line that names the file or option, what is wrong and the fix.

::

    GripflowError
    ├── CardError           a dataset card that does not load or validate
    ├── EpisodeError        an episode file that cannot be read (torn, foreign, corrupt)
    ├── CalibrationError    a calibration that cannot be built or read
    ├── DatasetError        a dataset that cannot serve what was asked of it
    ├── CheckpointError     a model checkpoint that cannot (or must not) be loaded
    ├── ViewError           a path or an option that cannot be viewed
    ├── OutputError         an output location that cannot be written
    │   └── LockedError     another gripflow process is writing there
    ├── CollectError        a collection run that cannot start or continue
    │   ├── RopeUnseen      a recording policy's camera could not read the rope; the episode ends ``unseen``
    │   └── CollectInterrupted   Ctrl-C; finished episodes are kept
    └── ApiError            talking to a robot over the CloudGripper API failed
        ├── ApiFormatError      a request or response without the platform's shape
        ├── ApiAuthError        the server refused the key (401)
        ├── ApiConnectionError  the server could not be reached, or the connection dropped
        ├── ApiServerError      the server kept failing (5xx, or a server error over the WebSocket)
        └── ApiRequestError     a request refused with an HTTP error (4xx): what gripflow serve answers, and
                                what the client reports of a refusal
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ApiAuthError", "ApiConnectionError", "ApiError", "ApiFormatError", "ApiRequestError", "ApiServerError", "CalibrationError", "CardError", "CheckpointError", "CollectError", "CollectInterrupted", "DatasetError",
           "EpisodeError", "GripflowError", "LockedError", "OutputError", "RopeUnseen", "ViewError"]


class GripflowError(Exception):
    """Root of every error gripflow raises on purpose."""


class CardError(GripflowError):
    """A dataset card that cannot be loaded; lists every problem at once, on one line.

    Parameters
    ----------
    source : str
        The card file (or card name) the problems were found in.
    problems : list of str
        One entry per problem, each naming the field and the fix.
    """

    def __init__(self, source: str, problems: list[str]):
        self.source = str(source)
        self.problems = list(problems)
        n = len(self.problems)
        super().__init__(f"{self.source}: {n} problem{'s' if n != 1 else ''} in card: " + "; ".join(self.problems))


class EpisodeError(GripflowError):
    """An episode file that cannot be read as a gripflow episode.

    ``torn`` is True when the file is an MCAP file cut short (no footer or summary), as a crash leaves one.
    """

    def __init__(self, path: str | Path, reason: str, *, torn: bool = False):
        self.path = Path(path)
        self.reason = reason
        self.torn = torn
        super().__init__(f"{self.path}: {reason}")


class CalibrationError(GripflowError):
    """A calibration that cannot be built or read."""


class DatasetError(GripflowError):
    """A dataset that cannot serve what was asked of it."""


class CheckpointError(GripflowError):
    """A checkpoint that cannot be loaded, or that is refused (it would run code, or fits another model)."""


class ViewError(GripflowError):
    """A path or an option that cannot be viewed."""


class OutputError(GripflowError):
    """An output location that cannot be written (not writable, full, exists, or one of the inputs)."""


class LockedError(OutputError):
    """Another live gripflow process holds the lock on this output."""


class CollectError(GripflowError):
    """A collection run that cannot start or continue."""


class RopeUnseen(CollectError):
    """A recording policy that plans from the camera could not read the rope (the episode ends ``unseen``)."""


class CollectInterrupted(CollectError):
    """Ctrl-C during a collection; finished episodes are kept."""


class ApiError(GripflowError):
    """Talking to a robot over the CloudGripper API failed."""


class ApiFormatError(ApiError, ValueError):
    """A request or a response that does not have the platform's shape."""


class ApiAuthError(ApiError):
    """The server refused the API key (HTTP 401)."""


class ApiConnectionError(ApiError):
    """The server could not be reached, or the connection dropped, after every retry."""


class ApiServerError(ApiError):
    """The server kept failing after every retry: 5xx answers, or server errors over the WebSocket."""


class ApiRequestError(ApiError):
    """A request refused with ``{"error": message}`` and the HTTP ``status`` (4xx): raised by ``gripflow serve``
    to answer it, and by the client when a server answers so."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = int(status)
