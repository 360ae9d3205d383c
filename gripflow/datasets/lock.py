"""An exclusive lock on an output (a collection, a dataset being written), held by one live process.

The lock is ``flock(2)`` on a small file that names the holder's PID. The kernel
drops it when the holder dies, however it dies, so a lock file left by a dead
process is simply taken over; a second live writer is refused at once with the
holder's PID. Locks are re-entrant within a process (the labeller holds its
dataset's lock while the dataset writer takes it again).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from gripflow.errors import LockedError, OutputError

__all__ = ["OutputLock", "sibling_lock_path"]

_HELD: dict[str, list] = {}  # lock file → [fd, depth], this process's


def sibling_lock_path(target: str | Path) -> Path:
    """The lock file for ``target`` when it lives beside it: ``parent/.NAME.lock``."""
    t = Path(target)
    return t.parent / f".{t.name}.lock"


class OutputLock:
    """``with OutputLock(lock_file, what="collection DIR"):`` holds the lock or raises :class:`LockedError`.

    Parameters
    ----------
    path : str or Path
        The lock file (created; removed again on release).
    what : str
        What is locked, for the message a second writer gets.
    """

    def __init__(self, path: str | Path, what: str):
        self.path = Path(path)
        self.what = what
        self._key = str(self.path.absolute())
        self._mine = False  # whether this instance holds one count of the process's hold

    def acquire(self) -> "OutputLock":
        if self._mine:
            return self
        held = _HELD.get(self._key)
        if held is not None:
            held[1] += 1
            self._mine = True
            return self
        while True:
            try:  # never through a symlink: a planted link must not make us truncate what it points at
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
            except OSError as exc:
                raise OutputError(f"{self.path}: cannot create the lock file ({exc.strerror}); "
                                  "choose another --out or fix its permissions") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise LockedError(f"{self.what}: another gripflow process (PID {pid}) is writing here; wait for it "
                                  "to finish, or choose another --out") from None
            try:  # the holder before us may have removed the file between our open and our lock: start again
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        text = os.pread(fd, 64, 0)
        if text.strip() and not text.strip().isdigit():
            os.close(fd)
            raise OutputError(f"{self.path}: exists and is not a gripflow lock file (it holds something other "
                              "than a PID); move it away")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _HELD[self._key] = [fd, 1]
        self._mine = True
        return self

    def release(self) -> None:
        """Give up this instance's hold (a second call does nothing); the last hold unlocks."""
        held = _HELD.get(self._key)
        if not self._mine or held is None:
            return
        self._mine = False
        held[1] -= 1
        if held[1] > 0:
            return
        del _HELD[self._key]
        try:
            self.path.unlink(missing_ok=True)  # while still holding it, so nobody locks a file we then remove
        finally:
            os.close(held[0])

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
