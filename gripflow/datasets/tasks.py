"""The task registry: every kind of episode gripflow records, one line each.

A task (rope, calibration, and next push, grasp, moving object) is a plug-in:
one folder per task in each stage, named by its ``kind``, found by that name.

======================================  ===============================================
folder                                  what the task brings
======================================  ===============================================
``gripflow/datasets/<kind>/``           ``card.py``: its card sections and cross-checks;
                                        ``schema.py``: its dataset's features (if labelled)
``gripflow/collectors/<kind>/``         ``WORKCELL``: its simulated workcell
``gripflow/labelers/<kind>/``           ``LABELLER``: raw episodes to dataset rows
``gripflow/loaders/<kind>/``            its training windows
``gripflow/models/<kind>/``             ``MODELS``: its models, their baselines, training
``gripflow/viz/<kind>/``                ``VIEW``: how its episodes and datasets are drawn
======================================  ===============================================

Adding a task is adding those folders and one line to :data:`TASKS` (plus its
section's field on :class:`~gripflow.datasets.card_specs.Card`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from gripflow.datasets.calibration.card import check_calibration_card
from gripflow.datasets.push.card import check_push_card
from gripflow.datasets.rope import schema as rope_schema
from gripflow.datasets.rope.card import check_rope_card
from gripflow.errors import GripflowError

__all__ = ["TASKS", "Task", "task"]


@dataclass(frozen=True)
class Task:
    """One kind of episode.

    Attributes
    ----------
    kind : str
        The card's ``kind`` and the episode header's ``workcell``; the name of the task's folders.
    summary : str
        One line for ``gripflow cards``.
    sections : tuple of str
        The card sections this kind requires (fields of :class:`~gripflow.datasets.card_specs.Card`).
    check : callable
        ``check(card) -> list[str]``: the problems that involve several of its fields.
    labels : str
        How its episodes become labels: ``"label"`` (``gripflow label``, its labeller), the
        command that uses them instead (``"calibrate"``: the truth is the label), or ``""``
        while the task has no labeller yet (it can be collected and viewed).
    marker : str or None
        A feature only this task's datasets have: how a LeRobot dataset that does not say its
        task (another tool's, or an older gripflow's) is recognised.
    """

    kind: str
    summary: str
    sections: tuple[str, ...]
    check: Callable[[object], list[str]]
    labels: str = "label"
    marker: str | None = None


#: Every task, by kind: one line each.
TASKS: dict[str, Task] = {t.kind: t for t in (
    Task("rope", "a rope grasped and pushed on the plate; nodes labelled in order from the taped tip",
         ("rope", "episode"), check_rope_card, marker=rope_schema.NODES),
    Task("calibration", "a red cube carried through a grid; makes the pixel-world calibration",
         ("calibration",), check_calibration_card, labels="calibrate"),
    Task("push", "a red object pushed across the plate by the closed fingers (the RGMC cloud track's objects)",
         ("push_object", "pushes"), check_push_card, labels=""),
)}


def task(kind: str, *, where: str = "") -> Task:
    """The task registered as ``kind``, or a :class:`GripflowError` that lists the known ones."""
    try:
        return TASKS[kind]
    except (KeyError, TypeError):
        raise GripflowError(f"{where + ': ' if where else ''}unknown task kind {kind!r}; known kinds: "
                            f"{', '.join(TASKS)}") from None
