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

from dataclasses import dataclass
from importlib import import_module

from gripflow.datasets.grasp import schema as grasp_schema
from gripflow.datasets.moving import schema as moving_schema
from gripflow.datasets.push import schema as push_schema
from gripflow.datasets.rl import schema as rl_schema
from gripflow.datasets.rope import schema as rope_schema
from gripflow.errors import GripflowError

__all__ = ["TASKS", "Task", "export_formats", "plugin", "resolve", "task"]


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
    check : str
        ``"module:function"``, ``function(card) -> list[str]``: the problems that involve several of
        its fields (loaded on use, so the registry stays light to import; :meth:`checks` runs it).
    labels : str
        How its episodes become labels: ``"label"`` (``gripflow label``, its labeller), the
        command that uses them instead (``"calibrate"``: the truth is the label), or ``""``
        while the task has no labeller yet (it can be collected and viewed).
    marker : str or None
        A feature only this task's datasets have: how a LeRobot dataset that does not say its
        task (another tool's, or an older gripflow's) is recognised.
    builds_on : tuple of str
        The tasks whose folders this one's may use (the RL task's scenes, sampler and planner are the
        grasp task's); every other task's stay out of its folders (``tests/test_house.py``).
    trials : tuple of (str, str) or ()
        How its datasets' actions are executed physically (``gripflow trial``): (``"module:function"``,
        one line for ``--help``); the function is ``f(dataset, out, *, trials, seed, sigma_m, workers,
        overwrite, progress)`` returning a summary with ``trials``, ``successes`` and ``table``.
    exports : tuple of (str, str, str)
        The field's own formats its datasets export to (``gripflow export FORMAT``): (format name,
        ``"module:function"``, one line for ``--help``); the function is
        ``f(dataset, out, *, overwrite, progress) -> dict`` (what it wrote, counted).
    """

    kind: str
    summary: str
    sections: tuple[str, ...]
    check: str
    labels: str = "label"
    marker: str | None = None
    exports: tuple[tuple[str, str, str], ...] = ()
    trials: tuple[str, str] | tuple[()] = ()
    builds_on: tuple[str, ...] = ()

    def checks(self, card) -> list[str]:
        """The task's cross-checks of ``card`` (its sections present)."""
        return resolve(self.check)(card)


#: Every task, by kind: one line each.
TASKS: dict[str, Task] = {t.kind: t for t in (
    Task("rope", "a rope grasped and pushed on the plate; nodes labelled in order from the taped tip",
         ("rope", "episode"), "gripflow.datasets.rope.card:check_rope_card", marker=rope_schema.NODES),
    Task("calibration", "a red cube carried through a grid; makes the pixel-world calibration",
         ("calibration",), "gripflow.datasets.calibration.card:check_calibration_card", labels="calibrate"),
    Task("push", "a red object pushed across the plate by the closed fingers (the RGMC cloud track's objects)",
         ("push_object", "pushes"), "gripflow.datasets.push.card:check_push_card", marker=push_schema.POSE,
         exports=(("mit-push", "gripflow.datasets.push.mit_push:export_mit_push",
                   "the MIT push dataset's per-push HDF5 files and names (Yu et al. 2016)"),)),
    Task("grasp", "objects dropped on the plate under an overhead depth camera (Dex-Net 2.0 scenes); antipodal "
                  "grasps labelled with force closure, robust Ferrari–Canny and the force SOCP",
         ("grasp_objects", "grasps"), "gripflow.datasets.grasp.card:check_grasp_card", marker=grasp_schema.ROBUST,
         exports=(("dexnet", "gripflow.datasets.grasp.export:export_dexnet",
                   "Dex-Net 2.0's tensors (tensors/<field>_%05d.npz, config.json) that GQ-CNN code trains on"),),
         trials=("gripflow.collectors.grasp.trials:run_trials",
                 "grasp datasets: each grasp approached, closed, lifted 12.5 cm and shaken on its replayed scene")),
    Task("rl", "the grasping environment (gripflow/GraspCloudGripper-v0) driven by a policy, a frame a step, "
               "with LeRobot's next.reward, next.done and next.success",
         ("grasp_objects", "grasps", "rl"), "gripflow.datasets.rl.card:check_rl_card", marker=rl_schema.REWARD,
         builds_on=("grasp",)),
    Task("moving", "one object carried along a path (linear, beside obstacles, circular, sinusoidal) and seen at "
                   "5 Hz with noise; its pose predicted, grasped while it moves (the grasping project's Task II)",
         ("grasp_objects", "grasps", "motion"), "gripflow.datasets.moving.card:check_moving_card",
         marker=moving_schema.TRUE_POSE, builds_on=("grasp",)),
)}


def task(kind: str, *, where: str = "") -> Task:
    """The task registered as ``kind``, or a :class:`GripflowError` that lists the known ones."""
    try:
        return TASKS[kind]
    except (KeyError, TypeError):
        raise GripflowError(f"{where + ': ' if where else ''}unknown task kind {kind!r}; known kinds: "
                            f"{', '.join(TASKS)}") from None


def export_formats() -> dict[str, tuple[str, str, str]]:
    """Every task's export formats: format name → (task kind, ``"module:function"``, help line)."""
    return {name: (t.kind, target, text) for t in TASKS.values() for name, target, text in t.exports}


def resolve(target: str):
    """The object a ``"module:name"`` string names (imported on this call)."""
    module, name = target.split(":")
    return getattr(import_module(module), name)


def plugin(stage: str, kind: str, name: str):
    """What ``gripflow/<stage>/<kind>/__init__.py`` declares as ``name`` (``WORKCELL``, ``LABELLER``,
    ``MODELS``, ``VIEW``, ``STATS``), or None when the task brings no such folder or name.

    A task folder that is there but fails to import (a missing library, a broken module) raises,
    rather than passing for a task without that stage.
    """
    package = f"gripflow.{stage}.{kind}"
    try:
        module = import_module(package)
    except ModuleNotFoundError as exc:
        if exc.name != package:
            raise
        return None
    return getattr(module, name, None)
