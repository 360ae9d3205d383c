"""Training and evaluating any task's model by name, on a dataset of that model's task."""

from __future__ import annotations

from pathlib import Path

from gripflow.datasets.lerobot_reader import read_dataset_kind
from gripflow.errors import CheckpointError, DatasetError, GripflowError
from gripflow.models.spec import ModelSpec, find_model

__all__ = ["evaluate_model", "read_run_model", "train_model"]


def _checked(name: str, dataset: str | Path) -> ModelSpec:
    spec = find_model(name)
    kind = read_dataset_kind(dataset)
    if kind != spec.kind:
        raise DatasetError(f"{dataset}: a {kind} dataset, and {spec.name} is a {spec.kind} model; "
                           f"train a {kind} model on it (see `gripflow train --help`)")
    return spec


def train_model(name: str, dataset: str | Path, run_dir: str | Path, options: dict, *, overwrite: bool = False,
                progress=None):
    """Train model ``name`` on ``dataset`` into ``run_dir``.

    Parameters
    ----------
    options : dict
        The model's options (its :attr:`~gripflow.models.spec.ModelSpec.options`, by ``dest``) and the
        budget, optimiser and split every model takes (``minutes``, ``epochs``, ``batch_size``, ``lr``,
        ``seed``, ``val_share``).
    progress : callable(epoch, steps, loss, elapsed_s, budget_s), optional

    Raises
    ------
    GripflowError
        For an unknown model, a dataset of another task, or options that make no model.
    """
    spec = _checked(name, dataset)
    return spec.entry("train")(dataset, run_dir, options, overwrite=overwrite, progress=progress)


def read_run_model(run_dir: str | Path) -> str:
    """The model a training run holds (``config.json``'s ``model``).

    Raises
    ------
    CheckpointError
        When ``run_dir`` is not a readable gripflow training run.
    """
    import json

    path = Path(run_dir) / "config.json"
    try:
        model = json.loads(path.read_text()).get("model")
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read ({exc.strerror}); is {run_dir} a `gripflow train` run?") from None
    except (ValueError, AttributeError, RecursionError) as exc:
        raise CheckpointError(f"{path}: not a run's config ({exc}); is {run_dir} a `gripflow train` run?") from None
    if not isinstance(model, str):
        raise CheckpointError(f"{path}: names no model; is {run_dir} a `gripflow train` run?")
    return model


def evaluate_model(name: str, run_dir: str | Path, dataset: str | Path, *, split: str = "auto", **rollout):
    """Evaluate the run of model ``name`` on ``dataset`` beside the model's baselines; ``rollout`` (``episodes``,
    ``seed``) is for models evaluated by running them in an environment."""
    if rollout and not find_model(name).rollouts:
        raise GripflowError(f"--{' --'.join(rollout)}: {name} is evaluated on its dataset's windows, not by running "
                            "it in an environment; leave it out")
    held = read_run_model(run_dir)
    if held != name:
        raise CheckpointError(f"{run_dir}: holds a run of model {held!r}, not {name}; evaluate it as "
                              f"`gripflow eval {held} {run_dir} DATASET`")
    spec = _checked(name, dataset)
    return spec.entry("evaluate")(run_dir, dataset, split=split, **rollout)
