"""What a task's view layer adds to ``gripflow view`` (and which report ``gripflow stats`` writes), and how
the viewer finds it by the episode's or dataset's kind.

``gripflow/viz/<kind>/__init__.py`` names its layer in ``VIEW`` (``"module:Class"``)
and its report module in ``STATS``. A kind without a folder is still viewed: the
image, the gripper, the waypoint and the quality flags are every task's.
"""

from __future__ import annotations

from importlib import import_module
from pathlib import Path

from gripflow.datasets.tasks import plugin, resolve

__all__ = ["ViewLayer", "stats_module", "view_layer"]


class ViewLayer:
    """A task's entities in the viewer; the base draws nothing of its own.

    Every method returns the entity paths it logged. ``rr`` is the ``rerun`` module, ``rec``
    the recording, ``t`` the (F,) frame times in seconds.
    """

    kind: str = ""
    #: dataset features :meth:`dataset` reads (those the dataset has are passed in ``cols``)
    features: tuple[str, ...] = ()

    def episode(self, rr, rec, t, sims: list[dict], camera) -> list[str]:
        """A raw episode's simulator truth; ``sims[f]`` is frame f's ``/sim`` arrays."""
        return []

    def dataset(self, rr, rec, cols: dict, lo: int, hi: int, t, units) -> list[str]:
        """One dataset episode's task features (rows ``lo:hi`` of ``cols``); ``units``: the dataset's units."""
        return []

    def predictions(self, rr, rec, root: Path, episode: int, run: str, t, cols: dict, lo: int, hi: int,
                    units) -> list[str]:
        """A trained run's predictions over the episode (``gripflow view --run``)."""
        from gripflow.errors import ViewError

        raise ViewError(f"{root}: {self.kind or 'this'} datasets have no model predictions to draw")

    def series(self) -> list[tuple[str, str]]:
        """Time-series panels as (entity origin, title)."""
        return []


def view_layer(kind: str) -> ViewLayer:
    """The view layer of task ``kind`` (the base layer when the task brings none)."""
    target = plugin("viz", kind, "VIEW")
    return ViewLayer() if target is None else resolve(target)()


def stats_module(kind: str, *, where: str | Path = ""):
    """The report module of task ``kind`` (``compute_stats``, ``merge_stats``, ``write_report``)."""
    from gripflow.errors import ViewError

    target = plugin("viz", kind, "STATS")
    if target is None:
        raise ViewError(f"{where}: {kind} datasets have no report yet (gripflow/viz/{kind}/ with STATS)")
    return import_module(target)
