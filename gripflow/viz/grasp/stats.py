"""``gripflow stats`` of grasp datasets: scenes, grasps and their labels' distributions, per card.

The figures are data (:class:`GraspStats`); several datasets merge into one report, and
:func:`write_report` draws the plots and writes ``summary.md``.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.grasp import schema
from gripflow.datasets.grasp.dexnet import POSITIVE_THRESHOLD
from gripflow.datasets.outputs import REPORT_TITLE, check_replaceable, writable_dir
from gripflow.viz.plots import figure, save

__all__ = ["GraspStats", "compute_stats", "merge_stats", "write_report"]


@dataclass(frozen=True)
class GraspStats:
    """What the grasp report shows: per grasp its card, robust and plain Ferrari–Canny, SOCP force, jaw width,
    whether its jaws are collision-free, and its object's identity."""

    root: str
    scenes: int
    card: np.ndarray  # (N,) str
    robust: np.ndarray
    ferrari_canny: np.ndarray
    max_force_n: np.ndarray
    width_m: np.ndarray
    collision_free: np.ndarray
    object_id: np.ndarray
    flagged: int = 0  # rows whose crop reaches outside the depth image
    kind: str = "grasp"
    rows: str = "grasps"  # what the command's summary calls the rows

    @property
    def grasps(self) -> int:
        return len(self.robust)

    @property
    def episodes(self) -> int:  # the name every task's report gives its episodes
        return self.scenes

    @property
    def frames(self) -> int:  # a grasp dataset's rows are its grasps
        return self.grasps


def compute_stats(root: str | Path) -> GraspStats:
    from gripflow.datasets.lerobot_reader import DatasetError, read_columns, read_episode_table, read_info

    root = Path(root)
    feats = read_info(root)["features"]
    missing = [k for k in schema.REQUIRED if k not in feats]
    if missing:
        raise DatasetError(f"{root}: not a grasp dataset: no {', '.join(missing)} feature")
    names = [schema.ROBUST, schema.FERRARI_CANNY, schema.POSE, schema.COLLISION_FREE, schema.OBJECT, schema.OK,
             "episode_index"]
    if schema.MAX_FORCE in feats:
        names.append(schema.MAX_FORCE)
    cols = read_columns(root, names)
    table = read_episode_table(root)
    card_of = {}
    for e, row in table.items():
        tasks = row.get("tasks")
        text = tasks[0] if isinstance(tasks, list) and tasks else str(tasks or "")
        m = re.search(r"\(([^)]+)\)\s*$", text)
        card_of[e] = m.group(1) if m else "grasp"
    ep = cols["episode_index"].ravel()
    n = len(ep)
    force = cols[schema.MAX_FORCE].ravel() if schema.MAX_FORCE in cols else np.full(n, np.nan)
    return GraspStats(str(root), len(table), np.array([card_of.get(int(e), "grasp") for e in ep]),
                      cols[schema.ROBUST].ravel().astype(np.float64),
                      cols[schema.FERRARI_CANNY].ravel().astype(np.float64), force.astype(np.float64),
                      cols[schema.POSE][:, 6].astype(np.float64), cols[schema.COLLISION_FREE].ravel().astype(bool),
                      cols[schema.OBJECT][:, 1].astype(np.int64), int((~cols[schema.OK].ravel().astype(bool)).sum()))


def merge_stats(parts: list[GraspStats]) -> GraspStats:
    """Several grasp datasets as one report: the grasps pooled, still per card."""
    if len(parts) == 1:
        return parts[0]
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return GraspStats(", ".join(p.root for p in parts), sum(p.scenes for p in parts), cat("card"), cat("robust"),
                      cat("ferrari_canny"), cat("max_force_n"), cat("width_m"), cat("collision_free"),
                      cat("object_id"), sum(p.flagged for p in parts))


def write_report(stats: GraspStats, out: str | Path) -> dict[str, Path]:
    """Write the PNG plots and ``summary.md`` into ``out`` (new, empty, or an earlier report); name → path."""
    out = Path(out)
    if check_replaceable(out, "report", option="writing the report"):
        shutil.rmtree(out)
    writable_dir(out)
    cards = sorted(set(stats.card.tolist()))
    files = {}
    plt, fig, ax = figure()
    top = max(float(np.percentile(stats.robust, 99)) if stats.grasps else 0.0, 2 * POSITIVE_THRESHOLD)
    ax.hist([np.clip(stats.robust[stats.card == c], 0, top) for c in cards], bins=40, stacked=True, label=cards)
    ax.axvline(POSITIVE_THRESHOLD, color="k", ls="--", label=f"positive above {POSITIVE_THRESHOLD}")
    ax.set_xlabel("robust Ferrari–Canny")
    ax.set_ylabel("grasps")
    ax.set_title("Grasp quality (Dex-Net's label)")
    ax.legend()
    files["quality"] = save(plt, fig, out / "quality.png")
    plt, fig, ax = figure()
    for c in cards:
        k = stats.card == c
        ax.scatter(stats.ferrari_canny[k], stats.robust[k], s=6, label=c)
    ax.axhline(POSITIVE_THRESHOLD, color="k", ls="--")
    ax.set_xlabel("Ferrari–Canny (the sampled grasp)")
    ax.set_ylabel("robust Ferrari–Canny (under pose and friction noise)")
    ax.set_title("What the noise takes away")
    ax.legend()
    files["robust_vs_plain"] = save(plt, fig, out / "robust_vs_plain.png")
    plt, fig, ax = figure()
    ax.hist([stats.width_m[stats.card == c] * 1e3 for c in cards], bins=30, stacked=True, label=cards)
    ax.set_xlabel("jaw width at the contacts (mm)")
    ax.set_ylabel("grasps")
    ax.set_title("Grasp widths")
    ax.legend()
    files["widths"] = save(plt, fig, out / "widths.png")
    files["summary"] = _write_markdown(stats, out / "summary.md", files, cards)
    return files


def _write_markdown(s: GraspStats, path: Path, files: dict, cards: list[str]) -> Path:
    lines = [REPORT_TITLE, "", f"Dataset: `{s.root}`", "", "| quantity | value |", "|---|---|",
             f"| scenes | {s.scenes} |", f"| grasps | {s.grasps} |",
             f"| objects | {len(np.unique(s.object_id))} |",
             f"| flagged (crop beyond the depth image) | {s.flagged} ({s.flagged / max(s.grasps, 1):.1%}) |"]
    if s.grasps:
        lines += [f"| positive (robust Ferrari–Canny > {POSITIVE_THRESHOLD}) | {(s.robust > POSITIVE_THRESHOLD).mean():.1%} |",
                  f"| collision-free | {s.collision_free.mean():.1%} |",
                  f"| hold the object's weight (force SOCP feasible) | {np.isfinite(s.max_force_n).mean():.1%} |"]
        f = s.max_force_n[np.isfinite(s.max_force_n)]
        if len(f):
            lines.append(f"| largest contact force needed, median | {np.median(f):.2f} N |")
    lines += ["", "| card | grasps | positive | collision-free | median width (mm) |", "|---|---|---|---|---|"]
    for c in cards:
        k = s.card == c
        lines.append(f"| {c} | {int(k.sum())} | {(s.robust[k] > POSITIVE_THRESHOLD).mean():.1%} | "
                     f"{s.collision_free[k].mean():.1%} | {np.median(s.width_m[k]) * 1e3:.1f} |")
    lines += [""] + [f"![{name}]({p.name})" for name, p in files.items() if p.suffix == ".png"]
    path.write_text("\n".join(lines) + "\n")
    return path
