"""What gripflow may write and remove: never an input, and with ``--overwrite`` only its own outputs.

Every output kind has a marker that says gripflow wrote it:

==============  ==========================================================
collection      ``manifest.json`` with ``"format": "gripflow.collection/1"``
dataset         ``meta/info.json`` and ``meta/gripflow.json``
label cache     ``.gripflow-label-cache`` (``DATASET.labels/``)
partial dataset ``.gripflow-partial`` (``DATASET.partial/``)
training run    ``config.json`` with ``"model"`` and ``"config"``
calibration     a JSON file with ``"format": "gripflow.calibration/1"``
eval table      a JSON object with ``"errors"`` (``gripflow eval --json``)
report          ``summary.md`` whose first line is ``# gripflow dataset report``
==============  ==========================================================

:func:`remove_output` removes a directory only when its marker is there and it
holds nothing but what gripflow writes into that kind of output.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Iterable
from pathlib import Path

from gripflow.errors import OutputError

__all__ = ["KINDS", "LABEL_CACHE_MARKER", "PARTIAL_MARKER", "REPORT_TITLE", "check_file_output", "check_marked_output", "check_not_input", "check_replaceable", "check_run_dir", "is_output", "remove_output", "writable_dir"]

LABEL_CACHE_MARKER = ".gripflow-label-cache"
PARTIAL_MARKER = ".gripflow-partial"
REPORT_TITLE = "# gripflow dataset report"

#: kind → the entries gripflow writes at the top of such an output (anything else there is not ours)
KINDS = {
    "dataset": {"data", "meta", "videos", "view.rrd", PARTIAL_MARKER},  # the marker, if killed just after the rename
    "label cache": {LABEL_CACHE_MARKER, "source"},  # plus each episode's .npz, .mp4, .video.json and their temporaries
    "partial dataset": {PARTIAL_MARKER, "data", "meta", "videos"},
    "report": None,  # *.png and summary.md
}


def _json(path: Path) -> dict | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def is_output(path: str | Path, kind: str) -> bool:
    """Whether ``path`` carries the marker of a gripflow output of ``kind``."""
    p = Path(path)
    if kind == "collection":
        return (_json(p / "manifest.json") or {}).get("format") == "gripflow.collection/1"
    if kind == "dataset":
        return (p / "meta" / "info.json").is_file() and _json(p / "meta" / "gripflow.json") is not None
    if kind == "label cache":
        return (p / LABEL_CACHE_MARKER).is_file()
    if kind == "partial dataset":
        return (p / PARTIAL_MARKER).is_file()
    if kind == "run":
        d = _json(p / "config.json") or {}
        return "model" in d and "config" in d
    if kind == "calibration":
        return (_json(p) or {}).get("format") == "gripflow.calibration/1"
    if kind == "eval table":
        return "errors" in (_json(p) or {})
    if kind == "report":
        try:
            with open(p / "summary.md") as f:
                return f.readline().strip() == REPORT_TITLE
        except OSError:
            return False
    raise ValueError(f"unknown output kind {kind!r}")


_DATASET_FILES = re.compile(r"(data/chunk-\d+/file-\d+\.parquet|videos/[^/]+/chunk-\d+/file-\d+\.mp4"
                            r"|meta/episodes/chunk-\d+/file-\d+\.parquet"
                            r"|meta/(info|stats|gripflow|calibration)\.json|meta/(tasks|gripflow_reasons)\.parquet"
                            r"|view\.rrd|" + re.escape(PARTIAL_MARKER) + ")")


_CACHE_SUFFIXES = (".npz", ".mp4", ".mp4.partial", ".video.json", ".video.json.tmp")


def _foreign_entries(path: Path, kind: str) -> list[str]:
    names = sorted(e.name for e in path.iterdir())
    if kind == "dataset":  # every file, at every depth, must be one a dataset holds
        files = (p.relative_to(path).as_posix() for p in sorted(path.rglob("*")) if not p.is_dir())
        return [f for f in files if not _DATASET_FILES.fullmatch(f)]
    if kind == "label cache":
        return [n for n in names if n not in KINDS[kind] and not n.endswith(_CACHE_SUFFIXES)]
    if kind == "report":
        return [n for n in names if not (n.endswith(".png") or n == "summary.md")]
    return [n for n in names if n not in KINDS[kind]]


def remove_output(path: str | Path, kind: str, *, option: str = "--overwrite") -> None:
    """Remove the gripflow output ``path`` of ``kind``; refuse anything gripflow did not write.

    An empty directory counts as removable; a missing one is nothing to do.

    Raises
    ------
    OutputError
        When ``path`` lacks the marker of ``kind`` or holds entries gripflow does not write there.
    """
    p = Path(path)
    if check_replaceable(p, kind, option=option):
        shutil.rmtree(p)
    elif p.is_dir():
        p.rmdir()


def check_replaceable(path: str | Path, kind: str, *, option: str = "--overwrite") -> bool:
    """Whether ``path`` is a non-empty gripflow output of ``kind`` (False: missing or empty).

    Raises
    ------
    OutputError
        When it is something else, as :func:`remove_output` would.
    """
    p = Path(path)
    if not p.exists() and not p.is_symlink():
        return False
    if p.is_symlink() or not p.is_dir():
        raise OutputError(f"{p}: not a gripflow {kind} (a file, not a directory); {option} removes only what "
                          "gripflow wrote: move it away or choose another output")
    if not any(p.iterdir()):
        return False
    if not is_output(p, kind):
        raise OutputError(f"{p}: not a gripflow {kind} (no marker file); {option} removes only what gripflow "
                          "wrote: move it away or choose another output")
    foreign = _foreign_entries(p, kind)
    if foreign:
        raise OutputError(f"{p}: holds {', '.join(foreign[:5])}{' ...' if len(foreign) > 5 else ''}, which gripflow "
                          f"did not write; {option} removes only what gripflow wrote: move those away first")
    return True


def check_file_output(path: str | Path, kind: str, *, overwrite: bool, option: str = "--out") -> None:
    """Refuse to write the file ``path`` over anything but an earlier gripflow output of ``kind``.

    Raises
    ------
    OutputError
        When ``path`` is a directory, its folder is missing, or it exists and either ``overwrite``
        is off or it is not a gripflow ``kind``.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{p}: is a directory; {option} names the file to write, e.g. {p}.json")
    if p.exists() and not overwrite:
        raise OutputError(f"{p}: exists; pass --overwrite to replace it")
    if p.exists() and not is_output(p, kind):
        raise OutputError(f"{p}: exists and is not a gripflow {kind}; only one of those is replaced: "
                          f"choose another {option}")
    if not p.parent.is_dir():
        raise OutputError(f"{p.parent}: no such directory; create it or choose another {option}")


def check_not_input(out: str | Path, inputs: Iterable[str | Path], *, option: str = "--out") -> None:
    """Refuse an output that is one of the inputs or a directory holding one.

    Raises
    ------
    OutputError
        Naming the input the output would overwrite or delete.
    """
    o = Path(out).resolve()
    for i in inputs:
        if i is None:
            continue
        r = Path(i).resolve()
        if o == r or o in r.parents:
            what = "is" if o == r else "holds"
            raise OutputError(f"{out}: {what} the input {i}; gripflow never overwrites or deletes its input: "
                              f"choose another {option}")


def writable_dir(path: str | Path, *, option: str = "--out") -> Path:
    """Create the directory ``path`` (and its parents) and check that files can be written in it.

    Raises
    ------
    OutputError
        When it is a file, or it cannot be created or written.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{p}: is a file, not a directory; choose another {option}")
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / f".gripflow-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{p}: cannot write there ({exc.strerror or exc}); choose another {option} "
                          "or fix its permissions") from None
    return p


def check_run_dir(run: str | Path, inputs: Iterable[str | Path], *, overwrite: bool) -> Path:
    """A training run's directory may be written: not an input, not a file, empty or a gripflow run (replaced
    only with ``overwrite``). Returns it as a Path.

    Raises
    ------
    OutputError
        Naming what is in the way and the fix.
    """
    run = Path(run)
    check_not_input(run, inputs)
    if run.exists() and not run.is_dir():
        raise OutputError(f"{run}: is a file, not a directory; choose another --out")
    if run.is_dir() and any(run.iterdir()) and not is_output(run, "run"):
        raise OutputError(f"{run}: holds files that are not a gripflow training run; choose another --out")
    if (run / "config.json").exists() and not overwrite:
        raise OutputError(f"{run}: holds a training run; pass --overwrite to replace it")
    return run


def check_marked_output(out: str | Path, *, overwrite: bool, marker: str, what: str) -> bool:
    """Whether ``out`` (a directory an export or a trial run writes) exists and may be replaced: it must not
    exist, or, with ``overwrite``, be empty or hold ``marker`` (what gripflow wrote there as ``what``).

    Raises
    ------
    OutputError
        When ``out`` exists without ``overwrite``, or holds files that are not ``what``.
    """
    out = Path(out)
    if not out.exists():
        return False
    if not overwrite:
        raise OutputError(f"{out}: exists; pass --overwrite to replace it")
    if out.is_dir() and any(out.iterdir()) and not (out / marker).is_file():
        raise OutputError(f"{out}: not a {what} (no {marker}); --overwrite removes only what gripflow wrote: "
                          "move it away or choose another --out")
    return True
