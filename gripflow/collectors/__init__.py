"""Simulated workcells that record episodes, and the collection runner.

Each task's workcell lives in its folder, ``gripflow/collectors/<kind>/``, whose
``WORKCELL`` names it as ``"module:Class"``. Workcells import PyBullet; they are
loaded on first use so that importing :mod:`gripflow.collectors` stays cheap.
The parts every workcell shares: :mod:`~gripflow.collectors.cell` (engine, walls,
plate, gripper bodies), :mod:`~gripflow.collectors.gripper` (finger geometry),
:mod:`~gripflow.collectors.imaging` (appearance, noise, frames, JPEG),
:mod:`~gripflow.collectors.motion` (gripper motions).
"""

from __future__ import annotations

from gripflow.datasets.tasks import plugin, resolve, task
from gripflow.errors import CollectError

__all__ = ["make_workcell", "workcell_class"]


def workcell_class(kind: str) -> type:
    """The workcell class of task ``kind`` (from ``gripflow.collectors.<kind>.WORKCELL``)."""
    task(kind)
    target = plugin("collectors", kind, "WORKCELL")
    if target is None:
        raise CollectError(f"task {kind!r} has no simulated workcell (gripflow/collectors/{kind}/ "
                           "with WORKCELL); it cannot be collected")
    return resolve(target)


def make_workcell(card, seed: int, episode_index: int):
    """The workcell for ``card.kind``, set up for one episode."""
    return workcell_class(card.kind)(card, seed, episode_index)
