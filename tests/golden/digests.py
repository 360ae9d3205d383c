"""Digests of a small collection and its labelled datasets: the proof that moving code changes no output.

Every rope card and the calibration card, two episodes each at fixed seeds, are
collected with short episodes; the ropes are labelled through a calibration made
from the calibration card. Episode files are hashed byte for byte; datasets by
their parquet values (column by column), their ``meta/`` files (but the
provenance, which names absolute paths) and their decoded video frames.

Run as a program to print the digests (``python -m tests.golden.digests``; ``--write`` records them).

Some outputs differ in their last bits between machine types: numpy and numba pick their SIMD
code by the CPU (AVX-512 or AVX2, fused multiply-adds), and the simulators and solvers carry
those ulps into the bytes. ``alternates`` records, per output, the digests seen on other machine
types for the same code (``--add-alternates`` adds this machine's where they differ from the
recorded ones, from committed code only). A code change that moves an output moves it on every
machine, so it matches neither. ``--write`` keeps an output's alternates where its digest did not
change, and keeps the recorded digest where this machine gives one of its alternates.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

SEEDS = {"calibration": 3, "rope-standard": 5, "rope-thick": 6, "rope-thin": 7, "push-cube": 8, "push-cylinder": 9,
         "push-t": 10, "grasp-primitives": 11, "grasp-random-objects": 12, "rl-grasp-primitives": 13,
         "rl-grasp-random-objects": 14, "moving-primitives": 15, "moving-random-objects": 16}
SHORT = {"episode.waypoints_min": 3, "episode.waypoints_max": 4, "episode.grasp_waypoints_min": 1,
         "episode.grasp_waypoints_max": 2}
CALIBRATION = {"calibration.grid_nx": 16, "calibration.grid_ny": 12}
PUSHES = {"pushes.pushes_min": 2, "pushes.pushes_max": 3, "pushes.speed_m_s": [0.04, 0.05]}
RL = {"rl.max_steps": 30}
MOVING = {"motion.duration_s": 1.2}
# grasp-random-objects is recorded at the scale its digests were first recorded at, on both machine types (its
# scenes differ in their last bits between them, above, and only a machine of each type can record its own):
# the card has since scaled its objects from 2-4 cm to 4-8 cm, which changes what it draws, not the code
PINNED = {"grasp-random-objects": {
    "grasp_objects.scale": [0.25, 0.35],
    "description": "pybullet_data's random_urdfs meshes, scaled to 2-4 cm, dropped on the plate, 1-3 per scene."}}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:20]


def dataset_digest(root: Path) -> dict:
    """Parquet values per column, the ``meta/`` files' bytes and decoded video frames of a LeRobot dataset."""
    import av
    import numpy as np
    import pyarrow.parquet as pq

    out = {}
    for path in sorted((root / "data").rglob("*.parquet")):
        table = pq.read_table(path)
        for name in table.column_names:
            values = table[name].combine_chunks()
            flat = values.flatten() if hasattr(values, "flatten") else values
            out[f"data:{name}"] = _sha(np.ascontiguousarray(flat.to_numpy(zero_copy_only=False)).tobytes())
    for path in sorted((root / "meta").rglob("*")):
        # the provenance and the calibration's copy name absolute (temporary) paths
        if path.is_file() and path.name not in ("gripflow.json", "calibration.json"):
            out[f"meta:{path.relative_to(root / 'meta')}"] = _sha(path.read_bytes())
    for path in sorted((root / "videos").rglob("*.mp4")):
        h = hashlib.sha256()
        n = 0
        with av.open(str(path)) as container:
            for frame in container.decode(video=0):
                h.update(frame.to_ndarray(format="rgb24").tobytes())
                n += 1
        out[f"video:{path.relative_to(root)}"] = f"{n} frames {h.hexdigest()[:20]}"
    return out


def compute(base: Path) -> dict:
    """Collect, calibrate and label under ``base``; the digests of every output."""
    from gripflow.collectors.run import collect
    from gripflow.datasets.card import known_cards, load_card
    from gripflow.datasets.tasks import TASKS
    from gripflow.labelers.calibration.calibrate import calibrate_directory
    from gripflow.labelers.run import label_directory

    digests: dict = {}
    for name in known_cards():
        card = load_card(name)
        overrides = {"calibration": CALIBRATION, "push": PUSHES, "grasp": {}, "rl": RL,
                     "moving": MOVING}.get(card.kind, SHORT) | PINNED.get(name, {})
        collect(load_card(name, overrides=overrides), base / name, episodes=2, seed=SEEDS[name])
        for f in sorted((base / name / "episodes").glob("*.mcap")):
            digests[f"{name}/{f.name}"] = _sha(f.read_bytes())
    calib = calibrate_directory(base / "calibration").save(base / "calibration.json")
    for name in known_cards():
        if TASKS[load_card(name).kind].labels != "label":  # the tasks with a labeller
            continue
        label_directory(base / name, calib, base / f"{name}-ds")
        for key, value in dataset_digest(base / f"{name}-ds").items():
            digests[f"{name}-ds/{key}"] = value
    return digests


GOLDEN = Path(__file__).with_name("digests.json")


if __name__ == "__main__":
    import subprocess
    import sys
    import tempfile

    from gripflow.collectors.record import versions

    old = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {"digests": {}, "alternates": {}}
    known = old.get("alternates", {})
    if "--add-alternates" in sys.argv:
        # a variant is this machine's reading of the code the digests were recorded from, never of a change
        dirty = subprocess.run(["git", "status", "--porcelain", "gripflow", "tests/golden/digests.py"],
                               capture_output=True, text=True, cwd=GOLDEN.parents[2]).stdout.strip()
        if dirty:
            sys.exit(f"--add-alternates: commit the code first (changed: {dirty.splitlines()[0]} ...)")
    with tempfile.TemporaryDirectory() as tmp:
        now = compute(Path(tmp))
    digests, alternates = dict(now), {}
    for k, v in now.items():
        if v in known.get(k, []):  # this machine is the alternate's: the recorded digest and its variants stand
            digests[k], alternates[k] = old["digests"][k], known[k]
        elif old["digests"].get(k) == v and k in known:  # unchanged here: its variants from elsewhere stand
            alternates[k] = known[k]
    if "--add-alternates" in sys.argv:  # this machine's variants beside the recorded digests, which stay
        digests, alternates = old["digests"], dict(old.get("alternates", {}))
        for k, v in now.items():
            if k in digests and digests[k] != v and v not in alternates.get(k, []):
                alternates[k] = sorted({*alternates.get(k, []), v})
    record = {"note": "Regenerate only in a commit that says which output changed and why: "
                      "python -m tests.golden.digests --write (--add-alternates: another machine type's variants)",
              "versions": old.get("versions", versions()) if "--add-alternates" in sys.argv else versions(), "digests": digests,
              "alternates": alternates}
    text = json.dumps(record, indent=1, sort_keys=True) + "\n"
    if "--write" in sys.argv or "--add-alternates" in sys.argv:
        GOLDEN.write_text(text)
    print(text, end="")
