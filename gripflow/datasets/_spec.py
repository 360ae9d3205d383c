"""The one helper card sections are declared with: a dataclass field carrying its validation bounds."""

from __future__ import annotations

from dataclasses import MISSING, field


def spec_field(default=MISSING, **bounds):
    """A dataclass field with validation bounds in its metadata.

    ``min``/``max`` are inclusive, ``gt`` exclusive, ``len`` fixes a tuple's length
    and ``choices`` lists a string's values; :func:`gripflow.datasets.load_card` checks them.
    """
    return field(default=default, metadata=bounds)
