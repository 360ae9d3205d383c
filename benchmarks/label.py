"""Labelling accuracy, quality flags, speed and calibration against simulator truth (issue: labelling),
and ``gripflow label`` end to end, MCAP episodes to a finished dataset with its video (issue: parallel
dataset writing).

Baselines, measured in the same run: for the nodes, plain ``skimage.skeletonize``, the
skeleton's longest path, nodes sampled uniformly along its pixels; for the writing,
lerobot 0.6.1's own ``LeRobotDataset.add_frame``/``save_episode`` (in ``.venv-lerobot``)
on the same frames and features, in its two modes (PNG frames encoded at
``save_episode`` with 4 writer threads, as ``lerobot-record`` does, and streaming
encoding); the faster one is the baseline.

A set of masks with defects drawn over the simulator's (gripflow.labelers.rope.defects: holes,
specks, ragged edges, cuts, each at three strengths) gives the yield and error per defect.

    python benchmarks/label.py [--episodes 3] [--e2e-episodes 4] [--defect-every 2] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _summary import write_summary  # noqa: E402

from gripflow.collectors.run import collect  # noqa: E402
from gripflow.datasets import CameraModel, load_card, read_episode  # noqa: E402
from gripflow.labelers.calibration.calibrate import calibrate_directory  # noqa: E402
from gripflow.runtime import frame_worker  # noqa: E402
from gripflow.labelers.rope.nodes import RopeParams, find_tip, label_frame, segment  # noqa: E402
from gripflow.labelers.rope.sequence import SequenceLabeller  # noqa: E402
from gripflow.labelers.rope.world import lift_to_height  # noqa: E402
from gripflow.labelers.rope.defects import DEFECT_KINDS, draw_defect  # noqa: E402
from gripflow.labelers.rope.contact import CONTACT_CLASSES, contact_class, contact_widths  # noqa: E402

ROPES = ("rope-thin", "rope-standard", "rope-thick")
ROOT = Path(__file__).resolve().parents[1]
LEROBOT_PY = ROOT / ".venv-lerobot" / "bin" / "python"
BAD_PX = 3.0  # a label whose mean node error exceeds this is a bad label


def baseline_nodes(mask: np.ndarray, n: int, tip) -> np.ndarray | None:
    """skimage.skeletonize, longest path through the skeleton's pixels, uniform sampling by pixel index."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order
    from skimage.morphology import skeletonize

    sk = skeletonize(mask)
    rc = np.argwhere(sk)
    if len(rc) < n:
        return None
    index = -np.ones(sk.shape, int)
    index[rc[:, 0], rc[:, 1]] = np.arange(len(rc))
    rows, cols = [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                r, c = rc[:, 0] + dr, rc[:, 1] + dc
                ok = (r >= 0) & (c >= 0) & (r < sk.shape[0]) & (c < sk.shape[1])
                j = np.full(len(rc), -1)
                j[ok] = index[r[ok], c[ok]]
                keep = j >= 0
                rows += np.flatnonzero(keep).tolist()
                cols += j[keep].tolist()
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(rc), len(rc))).tocsr()
    order, _ = breadth_first_order(g, 0, directed=False)
    far = order[-1]
    order, pred = breadth_first_order(g, far, directed=False)
    end = order[-1]
    path = [end]
    while path[-1] != far and pred[path[-1]] >= 0:
        path.append(pred[path[-1]])
    uv = rc[path][:, ::-1].astype(float)
    if tip is not None and np.linalg.norm(uv[-1] - tip) < np.linalg.norm(uv[0] - tip):
        uv = uv[::-1]
    return uv[np.linspace(0, len(uv) - 1, n).round().astype(int)]


def self_crossing(px: np.ndarray) -> bool:
    """Whether a polyline crosses itself (segments that are not neighbours intersect)."""
    a, b = px[:-1], px[1:]
    for i in range(len(a)):
        for j in range(i + 2, len(a)):
            d1, d2 = b[i] - a[i], b[j] - a[j]
            den = d1[0] * d2[1] - d1[1] * d2[0]
            if abs(den) < 1e-12:
                continue
            w = a[j] - a[i]
            t = (w[0] * d2[1] - w[1] * d2[0]) / den
            u = (w[0] * d1[1] - w[1] * d1[0]) / den
            if 0 <= t <= 1 and 0 <= u <= 1:
                return True
    return False


def evaluate(root: Path, episodes: int) -> dict:
    frame_worker()  # as a `gripflow label` worker: OpenCV on one thread (per core), frame buffers kept
    cal_card = load_card("calibration")
    collect(cal_card, root / "calib", episodes=1, seed=11)
    calib = calibrate_directory(root / "calib")
    rows = []
    clean = {}  # each card's forward labels, frame by frame, for the defect set
    label_s = 0.0
    warm = False
    for name in ROPES:
        card = load_card(name)
        collect(card, root / name, episodes=episodes, seed=0)
        params = RopeParams.from_card(card)
        for path in sorted((root / name / "episodes").glob("*.mcap")):
            # as `gripflow label` reads an episode: in order, each streak of flagged frames read again backwards
            seq = SequenceLabeller(params, calib)
            labels, truth = {}, []
            for frame in read_episode(path):
                img = frame.image.decode()
                if not warm:  # a worker's one-off start (imports, loading the compiled kernels) is not a frame's
                    label_frame(img, params, calibration=calib)
                    warm = True
                t0 = time.perf_counter()
                updates = seq.push(img)
                label_s += time.perf_counter() - t0
                # the defect set follows each frame's forward label: a streak's frames read again backwards were
                # read from the frame after them, which the defect set labels with a defect drawn over it
                clean.setdefault(name, []).append(updates[0][1])
                for k, lab, _ in updates:
                    labels[k] = lab
                gt_px = frame.sim["rope/nodes_px"]
                mask = segment(img, params)
                tip = find_tip(img, mask, params)
                base = baseline_nodes(mask, len(gt_px), None if tip is None else np.array(tip))
                truth.append((gt_px, frame.sim["rope/nodes_m"][:, :2], tip is not None,
                              np.linalg.norm(base - gt_px, axis=1).mean() if base is not None else np.inf,
                              contact_widths(gt_px, params.width_px)))
            for t, (gt_px, gt_m, tipped, base_err, contact) in enumerate(truth):
                lab = labels[t]
                err = np.linalg.norm(lab.nodes_px - gt_px, axis=1).mean() if np.isfinite(lab.nodes_px).all() else np.inf
                flip = np.linalg.norm(lab.nodes_px[::-1] - gt_px, axis=1).mean() if np.isfinite(err) else np.inf
                world = np.asarray(calib.pixel_to_world(lab.nodes_px)) if np.isfinite(err) else None
                err_plate_mm = np.nanmean(np.linalg.norm(world - gt_m, axis=1)) * 1e3 if world is not None else np.inf
                if world is not None:  # as `gripflow label` writes them: lifted to the rope's axis
                    world = lift_to_height(world, card.camera.position_m, card.rope.radius_m)
                err_mm = np.nanmean(np.linalg.norm(world - gt_m, axis=1)) * 1e3 if world is not None else np.inf
                rows.append({"card": name, "episode": path.stem, "frame": len(rows), "reason": lab.reason,
                             "ok": lab.ok, "err": err, "err_flip": flip, "err_mm": err_mm, "err_plate_mm": err_plate_mm,
                             "flipped": flip < err, "tip": tipped, "crossing": self_crossing(gt_px), "base": base_err,
                             "contact": contact})
    return {"rows": rows, "label_s": label_s, "calib": calib, "camera": CameraModel.from_spec(cal_card.camera),
            "clean": clean}


def contact_summary(rows: list[dict], target: float = 0.90) -> dict:
    """Each card's frames sorted by how much of the rope lies against itself in the truth
    (:func:`~gripflow.labelers.rope.contact.contact_widths`): each class's share of the frames and its
    unflagged share; the card's ceiling were every frame short of tangled to pass (the tangled ones as
    measured); and the share of its tangled frames that would have to pass, with all the others, to
    reach ``target``."""
    out = {}
    for card in ROPES:
        rs = [r for r in rows if r["card"] == card]
        by = {}
        for name, _ in CONTACT_CLASSES:
            cls = [r for r in rs if contact_class(r["contact"]) == name]
            by[name] = {"frames": len(cls), "share": len(cls) / max(len(rs), 1),
                        "unflagged_share": float(np.mean([r["ok"] for r in cls])) if cls else None}
        tangled = by[CONTACT_CLASSES[-1][0]]
        rest = 1.0 - tangled["share"]
        passed = tangled["unflagged_share"] or 0.0
        out[card] = {"classes": by, "ceiling_untangled_all_pass": rest + tangled["share"] * passed,
                     "tangled_pass_needed": max(0.0, (target - rest) / tangled["share"]) if tangled["frames"] else 0.0}
    return out


def defect_set(root: Path, calib, clean: dict, every: int) -> dict:
    """Each defect kind at each strength drawn over the clean mask of every ``every``-th frame the
    clean pass labelled (the simulator's rendered frame, segmented), then labelled as in an episode:
    with the clean label of the frame before as the previous frame's.

    Yield is the share of those frames that still pass (1.0: the defect costs nothing); the error is
    the unflagged labels' mean node error against the simulator's truth. At the middle strength the
    same frames are also labelled from scratch (no previous label to follow across a gap).
    """
    from dataclasses import replace

    from gripflow.datasets.geometry import resample_polyline

    out = {kind: {s: {"ok": 0, "n": 0, "err": [], "changed": 0, "scratch_ok": 0} for s in (1, 2, 3)}
           for kind in DEFECT_KINDS}
    for name in ROPES:
        card = load_card(name)
        params = RopeParams.from_card(card)
        cam = CameraModel.from_spec(card.camera)
        labels = clean[name]
        path = sorted((root / name / "episodes").glob("*.mcap"))[0]
        frames = [(k, f.image.decode(), f.sim["rope/nodes_px"], cam.project(f.sim["rope/centreline_m"]))
                  for k, f in enumerate(read_episode(path)) if k < len(labels) and labels[k].ok and k % every == 0]
        for kind in DEFECT_KINDS:
            for strength in (1, 2, 3):
                rng = np.random.default_rng(1000 * strength + DEFECT_KINDS.index(kind))
                line = {}

                def defect(img, mask, kind=kind, strength=strength, rng=rng, line=line):
                    drawn = draw_defect(mask, kind, strength, rng, width_px=params.width_px, centreline_px=line["px"])
                    line["changed"] = bool((drawn != mask).any())
                    return drawn

                q = replace(params, refiner=defect)
                cell = out[kind][strength]
                for k, img, gt, centre in frames:
                    line["px"] = resample_polyline(centre, 400)
                    lab = label_frame(img, q, prev=labels[k - 1] if k else None, calibration=calib)
                    cell["n"] += 1
                    cell["changed"] += line["changed"]
                    if lab.ok:
                        cell["ok"] += 1
                        cell["err"].append(float(np.linalg.norm(lab.nodes_px - gt, axis=1).mean()))
                    if strength == 2:  # the same defect where no previous label helps: from scratch
                        cell["scratch_ok"] += label_frame(img, q, calibration=calib).ok
    return {kind: {s: {"yield": c["ok"] / max(c["n"], 1), "error_px": float(np.mean(c["err"])) if c["err"] else float("nan"),
                       "frames": c["n"], "changed_share": c["changed"] / max(c["n"], 1),
                       **({"yield_from_scratch": c["scratch_ok"] / max(c["n"], 1)} if s == 2 else {})}
                   for s, c in by.items()} for kind, by in out.items()}


def end_to_end(root: Path, calib, episodes: int) -> dict:
    """``gripflow label`` from MCAP to a finished dataset, 1 and 2 workers, AV1 and H.264; lerobot's writer."""
    from gripflow.datasets import open_episode
    from gripflow.labelers.run import label_directory

    calib_file = root / "e2e-calib.json"
    calib.save(calib_file)
    raw = root / "e2e-raw"
    collect(load_card("rope-standard"), raw, episodes=episodes, seed=21)
    out = {}
    for codec in ("av1", "h264"):
        for workers in (1, 2):
            ds = root / f"e2e-{codec}-{workers}"
            t0 = time.perf_counter()
            s = label_directory(raw, calib_file, ds, workers=workers, video_codec=codec)
            seconds = time.perf_counter() - t0
            out[f"{codec}/{workers}"] = s.frames / seconds
            print(f"  gripflow label, {codec}, {workers} worker(s): {s.frames} frames in {seconds:.1f} s "
                  f"= {s.frames / seconds:.0f} frames/s")
            if (codec, workers) != ("av1", 2):
                shutil.rmtree(ds)
    frames_dir = root / "e2e-jpeg"  # the recorded images, for lerobot's writer (decoding them is not timed)
    for i, path in enumerate(sorted((raw / "episodes").glob("*.mcap"))):
        folder = frames_dir / f"{i:06d}"
        folder.mkdir(parents=True)
        with open_episode(path) as ep:
            for k, frame in enumerate(ep.frames()):
                (folder / f"{k:06d}.jpg").write_bytes(frame.image.data)
    if not LEROBOT_PY.exists():
        print("building .venv-lerobot (lerobot 0.6.1) for the baseline ...")
        subprocess.run(["make", ".venv-lerobot/.installed"], cwd=ROOT, check=True)
    for mode in ("record", "streaming"):
        run = subprocess.run([str(LEROBOT_PY), str(Path(__file__).with_name("_lerobot_write.py")),
                              str(root / "e2e-av1-2"), str(frames_dir), str(root / f"e2e-lerobot-{mode}"), mode],
                             capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"})
        if run.returncode != 0:
            raise SystemExit(f"lerobot's writer failed ({mode}):\n{run.stderr[-3000:]}")
        res = json.loads(run.stdout.strip().splitlines()[-1])
        out[f"lerobot/{mode}"] = res["frames_per_s"]
        print(f"  lerobot 0.6.1 writer ({mode}): {res['frames']} frames in {res['seconds']:.1f} s "
              f"= {res['frames_per_s']:.0f} frames/s")
    return out


def calibration_error(calib, cam) -> tuple[float, float]:
    """Pixel→world RMS error (mm) on dense held-out points, for the tables and the homography."""
    px, world = calib.points
    rng = np.random.default_rng(7)
    xy = rng.uniform(world.min(0) + 0.001, world.max(0) - 0.001, (5000, 2))
    uv = cam.project(xy)
    lut = np.asarray(calib.pixel_to_world(uv))
    ok = np.isfinite(lut).all(axis=1)
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    return (rms(np.linalg.norm(lut[ok] - xy[ok], axis=1) * 1e3),
            rms(np.linalg.norm(calib.homography_pixel_to_world(uv) - xy, axis=1) * 1e3))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=3,
                        help="episodes per rope card (default 3; one alone hid a loop read the wrong way round on others)")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--rows", metavar="PATH", help="also write every frame's errors and flags here (CSV)")
    parser.add_argument("--defect-every", type=int, default=2,
                        help="the defect set takes every N-th labelled frame of each card (0 skips it)")
    parser.add_argument("--e2e-episodes", type=int, default=4,
                        help="rope-standard episodes for the end-to-end writing runs (0 skips them)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="gripflow-label-bench-") as tmp:
        res = evaluate(Path(tmp), args.episodes)
        defects = defect_set(Path(tmp), res["calib"], res["clean"], args.defect_every) if args.defect_every > 0 else None
        e2e = end_to_end(Path(tmp), res["calib"], args.e2e_episodes) if args.e2e_episodes > 0 else None
    rows = res["rows"]
    if args.rows:
        import pandas as pd

        pd.DataFrame(rows).to_csv(args.rows, index=False)
    ok = [r for r in rows if r["ok"]]
    err = np.array([r["err"] for r in ok])
    err_mm = np.array([r["err_mm"] for r in ok])
    cross = np.array([r["err"] for r in ok if r["crossing"]])
    tipped = [r for r in rows if r["tip"] and np.isfinite(r["err"])]
    traced = [r for r in tipped if min(r["err"], r["err_flip"]) <= BAD_PX]
    bad = np.array([not np.isfinite(r["err"]) or r["err"] > BAD_PX or r["flipped"] for r in rows])
    flagged = np.array([not r["ok"] for r in rows])
    precision = float((bad & flagged).sum() / max(flagged.sum(), 1))
    recall = float((bad & flagged).sum() / max(bad.sum(), 1))
    base = np.array([r["base"] for r in ok])
    calib_mm, hom_mm = calibration_error(res["calib"], res["camera"])
    summary = {
        "frames": len(rows), "unflagged_share": len(ok) / len(rows),
        "node_error_px_mean": float(err.mean()), "node_error_px_p95": float(np.percentile(err, 95)),
        "node_error_px_max": float(err.max()), "node_error_mm_mean": float(err_mm.mean()),
        "node_error_mm_p95": float(np.percentile(err_mm, 95)), "node_error_mm_max": float(err_mm.max()),
        "node_error_mm_mean_before_parallax": float(np.mean([r["err_plate_mm"] for r in ok])),
        "crossing_frames": int(sum(r["crossing"] for r in rows)),
        "crossing_node_error_px_mean": float(cross.mean()) if len(cross) else float("nan"),
        "order_correct_share": float(np.mean([not r["flipped"] for r in tipped])) if tipped else float("nan"),
        # the same where the nodes trace the rope (either way round within BAD_PX): order means something there
        "order_correct_share_traced": float(np.mean([not r["flipped"] for r in traced])) if traced else float("nan"),
        "order_correct_share_unflagged": float(np.mean([not r["flipped"] for r in tipped if r["ok"]]))
        if any(r["ok"] for r in tipped) else float("nan"),
        "qa_precision": precision, "qa_recall": recall,
        "frames_per_s_per_core": len(rows) / res["label_s"],
        "baseline_node_error_px_mean": float(np.mean(base[np.isfinite(base)])),
        "calib_rms_mm": calib_mm, "homography_rms_mm": hom_mm,
        "flag_share_by_card": {c: float(np.mean([not r["ok"] for r in rows if r["card"] == c])) for c in ROPES},
        "unflagged_share_by_card": {c: float(np.mean([r["ok"] for r in rows if r["card"] == c])) for c in ROPES},
    }
    summary["unflagged_share_min"] = min(summary["unflagged_share_by_card"].values())
    summary["unflagged_share_by_contact"] = contact_summary(rows)
    print(f"{len(rows)} frames, {len(ok)} unflagged ({summary['unflagged_share']:.0%}); lowest card "
          f"{summary['unflagged_share_min']:.0%} (target >= 90%): " +
          ", ".join(f"{c} {v:.0%}" for c, v in summary["unflagged_share_by_card"].items()))
    for card, c in summary["unflagged_share_by_contact"].items():
        print(f"  {card}: " + ", ".join(f"{name} {v['share']:.0%} of frames, " +
                                        ("none" if v["unflagged_share"] is None else f"{v['unflagged_share']:.0%}") +
                                        " unflagged" for name, v in c["classes"].items()) +
              f"; every untangled frame passing gives {c['ceiling_untangled_all_pass']:.0%}, 90% needs "
              f"{c['tangled_pass_needed']:.0%} of the tangled")
    print(f"node error px  mean {summary['node_error_px_mean']:.2f}  p95 {summary['node_error_px_p95']:.2f}  "
          f"max {summary['node_error_px_max']:.2f}   (target mean <= 1.0)")
    print(f"node error mm  mean {summary['node_error_mm_mean']:.2f}  p95 {summary['node_error_mm_p95']:.2f}  "
          f"(before the parallax correction {summary['node_error_mm_mean_before_parallax']:.2f})")
    print(f"baseline (skeletonize + longest path + uniform) mean {summary['baseline_node_error_px_mean']:.2f} px "
          f"-> ratio {summary['node_error_px_mean'] / summary['baseline_node_error_px_mean']:.2f}")
    print(f"crossing frames {summary['crossing_frames']}: unflagged mean {summary['crossing_node_error_px_mean']:.2f} px "
          f"(target <= 2.0)")
    print(f"order correct {summary['order_correct_share']:.1%} of frames with a visible tip (target 100%); "
          f"{summary['order_correct_share_traced']:.1%} of those whose nodes trace the rope, "
          f"{summary['order_correct_share_unflagged']:.1%} of the unflagged")
    print(f"QA precision {precision:.2f} recall {recall:.2f} (targets >= 0.95)")
    print(f"{summary['frames_per_s_per_core']:.0f} frames/s per core (target >= 300)")
    print(f"calibration {calib_mm:.3f} mm RMS vs homography {hom_mm:.3f} mm (target <= 0.3)")
    if e2e is not None:
        lerobot = max(e2e["lerobot/record"], e2e["lerobot/streaming"])
        summary.update({
            "e2e_frames_per_s": e2e["av1/2"], "e2e_frames_per_s_1_worker": e2e["av1/1"],
            "e2e_scaling_efficiency": e2e["av1/2"] / (2 * e2e["av1/1"]),
            "e2e_frames_per_s_h264": e2e["h264/2"], "e2e_frames_per_s_h264_1_worker": e2e["h264/1"],
            "e2e_scaling_efficiency_h264": e2e["h264/2"] / (2 * e2e["h264/1"]),
            "lerobot_writer_frames_per_s": lerobot, "lerobot_writer_frames_per_s_record": e2e["lerobot/record"],
            "lerobot_writer_frames_per_s_streaming": e2e["lerobot/streaming"],
            "e2e_vs_lerobot_writer": e2e["av1/2"] / lerobot, "e2e_h264_vs_lerobot_writer": e2e["h264/2"] / lerobot,
        })
        print(f"end to end (AV1): {summary['e2e_frames_per_s']:.0f} frames/s with 2 workers (target >= 250), "
              f"scaling {summary['e2e_scaling_efficiency']:.2f} (target >= 0.8), "
              f"{summary['e2e_vs_lerobot_writer']:.2f}x lerobot's writer (target >= 3)")
        print(f"end to end (H.264): {summary['e2e_frames_per_s_h264']:.0f} frames/s with 2 workers, scaling "
              f"{summary['e2e_scaling_efficiency_h264']:.2f}")
    if defects is not None:
        errs = [v["error_px"] for by in defects.values() for v in by.values() if np.isfinite(v["error_px"])]
        summary.update({
            "defect_yield_min": min(defects[k][2]["yield"] for k in DEFECT_KINDS),
            "defect_error_px_mean": float(np.mean(errs)) if errs else float("nan"),
            "defects": {k: {str(s): v for s, v in by.items()} for k, by in defects.items()},
        })
        print("defects (yield of the frames the clean pass labels / error px), strengths 1 2 3:")
        for k, by in defects.items():
            print(f"  {k:7s} " + "   ".join(f"{by[s]['yield']:.2f} / {by[s]['error_px']:.2f}" for s in (1, 2, 3))
                  + f"   (middle strength from scratch {by[2]['yield_from_scratch']:.2f}; "
                    f"the defect changed {min(by[s]['changed_share'] for s in (1, 2, 3)):.0%}+ of the masks)")
        print(f"lowest yield at the middle strength {summary['defect_yield_min']:.2f} (target >= 0.90), "
              f"mean error {summary['defect_error_px_mean']:.2f} px (target <= 1.5)")
    write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
