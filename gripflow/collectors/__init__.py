"""Simulated workcells that record episodes, and the collection runner.

Workcells import PyBullet; they are loaded on first use so that importing
:mod:`gripflow.collectors` stays cheap.
"""

from __future__ import annotations

from importlib import import_module

__all__ = ["WORKCELLS", "make_workcell"]

#: Workcell kind → "module:class"; a card's ``kind`` picks one.
WORKCELLS = {
    "rope": "gripflow.collectors.rope:RopeWorkcell",
    "calibration": "gripflow.collectors.calibration:CalibrationWorkcell",
}


def make_workcell(card, seed: int, episode_index: int):
    """The workcell for ``card.kind``, set up for one episode."""
    module, cls = WORKCELLS[card.kind].split(":")
    return getattr(import_module(module), cls)(card, seed, episode_index)
