"""Hostile files for the tests: pickles that run code when loaded (they create a marker file)."""

from __future__ import annotations

from pathlib import Path


class Payload:
    """Unpickling this calls ``open(marker, "w")``: proof that code from the file ran."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def plant_npz(path: Path, marker: Path, **arrays) -> Path:
    """An ``.npz`` whose object array runs code when loaded with ``allow_pickle=True``."""
    import numpy as np

    obj = np.empty(1, dtype=object)
    obj[0] = Payload(marker)
    np.savez(path, __reasons=obj, __source=obj, **arrays)
    return path


def plant_checkpoint(path: Path, marker: Path) -> Path:
    """A torch checkpoint that runs code when loaded with ``weights_only=False``."""
    import torch

    torch.save({"weight": Payload(marker)}, path)
    return path
