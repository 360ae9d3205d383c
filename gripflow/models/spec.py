"""What a model plug-in declares, without importing torch: its name, its task, its options, its entry points.

Each task's ``gripflow/models/<kind>/__init__.py`` lists its models in ``MODELS``
(a tuple of :class:`ModelSpec`); :func:`model_specs` gathers them for every task
in :data:`gripflow.datasets.tasks.TASKS`. ``gripflow train --help`` lists them by
kind, and each model's options become ``gripflow train MODEL``'s.
"""

from __future__ import annotations

from dataclasses import dataclass

from gripflow.datasets.tasks import TASKS, plugin, resolve
from gripflow.errors import GripflowError

__all__ = ["ModelSpec", "Option", "find_model", "model_specs"]


@dataclass(frozen=True)
class Option:
    """One model option, as the command line takes it and as the model's entry point receives it.

    ``kind`` is ``"int"``, ``"float"`` or ``"flag"``; ``lo``/``hi`` bound a number (``above``:
    strictly above ``lo``). ``dest`` is the key in the options the entry point is given.
    """

    flag: str
    dest: str
    kind: str
    default: object
    help: str
    lo: float | None = None
    hi: float | None = None
    above: bool = False
    metavar: str | None = None


@dataclass(frozen=True)
class ModelSpec:
    """A model of one task, with its baselines, and where its code is (``"module:function"``, loaded on use).

    ``train(dataset, run_dir, options, *, overwrite, progress)`` returns a result with
    ``describe() -> list[str]``; ``evaluate(run_dir, dataset, *, split)`` returns one with
    ``describe()``, ``to_dict()`` and ``ratio(k)`` (model over best baseline).
    """

    name: str
    kind: str
    summary: str
    description: str
    baselines: tuple[str, ...]
    options: tuple[Option, ...]
    train: str
    evaluate: str
    #: the command line's training defaults where this model's recipe differs (``minutes``, ``batch_size``,
    #: ``lr``, ``epochs``, ``val_share``), as (dest, value) pairs
    train_defaults: tuple[tuple[str, object], ...] = ()
    #: evaluated by running it in an environment (``gripflow eval --episodes N --seed S``), not on windows
    rollouts: bool = False

    def entry(self, which: str):
        """The ``train`` or ``evaluate`` function (imports the model's code, torch with it)."""
        return resolve(getattr(self, which))


def model_specs() -> dict[str, ModelSpec]:
    """Every task's models, by name, in the order of the task registry."""
    out: dict[str, ModelSpec] = {}
    for kind in TASKS:
        for spec in plugin("models", kind, "MODELS") or ():
            if spec.name in out:
                raise GripflowError(f"model name {spec.name!r} is declared by tasks {out[spec.name].kind!r} "
                                    f"and {spec.kind!r}; model names must be unique")
            out[spec.name] = spec
    return out


def find_model(name: str) -> ModelSpec:
    """The model called ``name``, or a :class:`GripflowError` that lists the known ones by task."""
    specs = model_specs()
    if name not in specs:
        known = "; ".join(f"{s.kind}: {s.name}" for s in specs.values()) or "none"
        raise GripflowError(f"unknown model {name!r}; known models: {known}")
    return specs[name]
