"""The writers' lifecycle: ``with Writer(...) as w:`` finishes on success and aborts on any failure."""

from __future__ import annotations


class FinishOrAbort:
    """A context manager for writers with ``finish()`` and ``abort()``.

    Leaving the block normally finishes the output; an exception in the block, or in
    ``finish()`` itself, aborts it (removing what is unfinished) and propagates.
    """

    def finish(self):  # pragma: no cover - every writer defines it
        raise NotImplementedError

    def abort(self) -> None:  # pragma: no cover - every writer defines it
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
            return
        try:
            self.finish()
        except BaseException:
            self.abort()
            raise
