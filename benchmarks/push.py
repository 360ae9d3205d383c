"""The push task against simulator truth (issue: pushing): labels, models, push-to-target, pace.

* Labels: the labeller's object pose on every frame of every card's episodes against
  the simulator's, beside the RGMC evaluator's own method on the same frames (red
  HSV mask in the undistorted image, largest contour, the footprint as a template
  at 5° steps, ECC refinement).
* Models: the learned and the hybrid push models trained on the cards' labelled datasets (their
  train episodes), and the physics model (each episode's centre of mass and pusher friction
  learned from its earlier contact steps), rolled out over the held-out episodes' windows beside
  the analytic model with the card's nominal parameters (it never sees an episode's friction or
  centre of mass); and the same trained on two shapes, tested on the third (each shape in turn).
* Pace: robot time (as for the rope: ``real_pose_period_s`` per recorded pose) per
  second of wall time, one core, collecting the same episodes.

The data (a calibration and ``--episodes`` episodes per card) is made once and
cached in ``.bench/push/<tag>/``, the tag a digest of the push collector's code (a new
simulator gives new episodes).

    python benchmarks/push.py [--episodes 6] [--model-episodes 24] [--minutes 3] [--json PATH]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _summary import write_summary  # noqa: E402

from gripflow.datasets import load_card, open_episode  # noqa: E402
from gripflow.datasets.layout import find_episodes  # noqa: E402
from gripflow.datasets.push import schema  # noqa: E402
from gripflow.datasets.push.card import footprint_m  # noqa: E402
from gripflow.datasets.push.mechanics import wrap_angle  # noqa: E402
from gripflow.labelers.calibration.lookup import load_calibration  # noqa: E402
from gripflow.labelers.push.episode import label_episode  # noqa: E402
from gripflow.labelers.push.pose import symmetry_order  # noqa: E402
from gripflow.runtime import frame_worker  # noqa: E402

CARDS = ("push-cube", "push-cylinder", "push-t")
ROOT = Path(__file__).resolve().parents[1]


def collector_tag() -> str:
    """A digest of the push collector's sources and the physics it steps (its kernel and mechanics, in
    ``datasets/push/``): its episodes are cached under it."""
    import hashlib

    h = hashlib.sha256()
    physics = [ROOT / "gripflow" / "datasets" / "push" / f for f in ("quasistatic_kernel.py", "contact_kernel.py",
                                                                     "mechanics.py")]
    for f in sorted((ROOT / "gripflow" / "collectors" / "push").glob("*.py")) + physics:
        h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()[:10]


CACHE = ROOT / ".bench" / "push" / collector_tag()


# -- data -------------------------------------------------------------------------------------------
def make_data(root: Path, episodes: int) -> dict:
    """The calibration and each card's episodes (collected once; a resume keeps finished episodes)."""
    from gripflow.collectors.run import collect
    from gripflow.labelers.calibration.calibrate import calibrate_directory

    root.mkdir(parents=True, exist_ok=True)
    calib = root / "calib.json"
    if not calib.exists():
        collect(load_card("calibration"), root / "calib", episodes=1, seed=11)
        calibrate_directory(root / "calib").save(calib)
    for i, name in enumerate(CARDS):
        collect(load_card(name), root / name, episodes=episodes, seed=100 + i, workers=2)
    return {"calibration": calib}


def measure_pace(episodes: int) -> dict:
    """Collect each card's episodes afresh on one worker (one core): robot time over wall time."""
    import tempfile

    from gripflow.collectors.run import collect

    out = {}
    with tempfile.TemporaryDirectory(prefix="gripflow-push-pace-") as tmp:
        for i, name in enumerate(CARDS):
            s = collect(load_card(name), Path(tmp) / name, episodes=episodes, seed=900 + i, workers=1)
            out[name] = {"frames": s.frames, "robot_time_s": s.robot_time_s, "wall_s": s.wall_s, "pace": s.pace}
    return out


# -- the competition evaluator's method -----------------------------------------------------------
class Baseline:
    """Red HSV mask in the undistorted image, largest contour, the footprint as a template at 5° steps, ECC.

    The pose comes back to the plate through the pinhole model (the image is undistorted first).
    ``camera`` is (K (3, 3), distortion (5,), R (3, 3) world from camera, position (3,) m, (w, h) px):
    :func:`fitted_camera` fits it to the same cube grid the labeller's calibration holds, or
    :func:`exact_camera` takes the simulator's own.
    """

    def __init__(self, card, camera):
        import cv2

        self.cv2 = cv2
        self.K, self.dist, self.R, self.position, (w, h) = camera
        self.depth_m = -self.position[2]  # the plate is z = 0, the camera below it
        self.scale = self.K[0, 0] / self.depth_m  # px per m in the undistorted image (fx ≈ fy)
        self.fp = footprint_m(card.push_object)
        self.disc = card.push_object.shape == "disc"
        self.period = 2 * math.pi / (symmetry_order(self.fp) if not self.disc else 1)
        self.maps = cv2.initUndistortRectifyMap(self.K, self.dist, None, self.K, (w, h), cv2.CV_32FC1)
        half = int(math.ceil(np.linalg.norm(self.fp, axis=1).max() * self.scale)) + 6
        self.half = half
        self.templates = []
        for theta in np.arange(0.0, self.period if not self.disc else 1e-9, math.radians(5.0)):
            self.templates.append((theta, self._template(theta)))

    def _template(self, theta: float) -> np.ndarray:
        c, s = math.cos(theta), math.sin(theta)
        pts = self.fp @ np.array([[c, s], [-s, c]]) * self.scale + self.half
        img = np.zeros((2 * self.half + 1, 2 * self.half + 1), np.uint8)
        self.cv2.fillPoly(img, [np.rint(pts * 16).astype(np.int32)], 255, self.cv2.LINE_AA, 4)
        return img

    def pose(self, image_bgr: np.ndarray):
        cv2 = self.cv2
        und = cv2.remap(image_bgr, *self.maps, cv2.INTER_LINEAR)
        hsv = cv2.cvtColor(und, cv2.COLOR_BGR2HSV)
        mask = (cv2.inRange(hsv, (0, 120, 70), (10, 255, 255)) | cv2.inRange(hsv, (170, 120, 70), (180, 255, 255)))
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None
        big = max(contours, key=cv2.contourArea)
        m = cv2.moments(big)
        if m["m00"] <= 0:
            return None
        cu, cv = m["m10"] / m["m00"], m["m01"] / m["m00"]
        blob = np.zeros_like(mask)
        cv2.drawContours(blob, [big], -1, 255, -1)
        u0, v0 = int(round(cu)) - self.half, int(round(cv)) - self.half
        size = 2 * self.half + 1
        if u0 < 0 or v0 < 0 or u0 + size > blob.shape[1] or v0 + size > blob.shape[0]:
            return None
        crop = blob[v0:v0 + size, u0:u0 + size]
        # the template's centre is the footprint's origin; match its area centroid to the blob's first
        best, best_theta, best_t = -1.0, 0.0, None
        for theta, tpl in self.templates:
            tm = cv2.moments(tpl)
            shift = (tm["m10"] / tm["m00"] - self.half, tm["m01"] / tm["m00"] - self.half)
            M = np.float32([[1, 0, (cu - u0 - self.half) - shift[0]], [0, 1, (cv - v0 - self.half) - shift[1]]])
            moved = cv2.warpAffine(tpl, M, (size, size))
            score = float((moved.astype(np.float32) * crop).sum() / (np.sqrt((moved.astype(np.float32) ** 2).sum() *
                                                                          (crop.astype(np.float32) ** 2).sum()) + 1e-9))
            if score > best:
                best, best_theta, best_t = score, theta, M
        if self.disc:
            u, v, theta = cu, cv, math.nan
        else:
            # ECC: a Euclidean warp taking the template (at the chosen angle, placed) onto the blob's crop
            tpl = self._template(best_theta).astype(np.float32) / 255
            warp = np.float32([[1, 0, best_t[0, 2]], [0, 1, best_t[1, 2]]])
            try:
                _, warp = cv2.findTransformECC(tpl, crop.astype(np.float32) / 255, warp, cv2.MOTION_EUCLIDEAN,
                                               (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-5), None, 5)
            except cv2.error:
                pass
            # the template's origin (its centre) after the warp, in the crop; the warp turns it by its angle
            u, v = warp @ np.array([self.half, self.half, 1.0]) + [u0, v0]
            theta = best_theta + math.atan2(warp[1, 0], warp[0, 0])
        ray = self.R @ np.array([(u - self.K[0, 2]) / self.K[0, 0], (v - self.K[1, 2]) / self.K[1, 1], 1.0])
        at = self.position - ray * (self.position[2] / ray[2])  # where it meets the plate (z = 0)
        turn = 1.0 if np.linalg.det(self.R) > 0 else -1.0
        return np.array([at[0], at[1], turn * theta])


def exact_camera(cam) -> tuple:
    """The simulator's own camera (privileged: the real cell's is known only through a calibration)."""
    return cam.K, np.asarray(cam.distortion, np.float64), cam.R, np.asarray(cam.position_m, np.float64), \
        (cam.width_px, cam.height_px)


def fitted_camera(calib, cam) -> tuple:
    """A camera fitted (OpenCV's calibrateCamera, one planar view) to the cube grid of the labeller's calibration."""
    import cv2

    px, world = calib.points
    obj = np.column_stack([world, np.zeros(len(world))]).astype(np.float32)
    guess = np.array([[cam.width_px * 0.7, 0, cam.width_px / 2], [0, cam.width_px * 0.7, cam.height_px / 2],
                      [0, 0, 1]], np.float64)
    _, K, dist, rv, tv = cv2.calibrateCamera([obj], [px.astype(np.float32)], (cam.width_px, cam.height_px), guess,
                                             None, flags=cv2.CALIB_USE_INTRINSIC_GUESS)
    R_cw, _ = cv2.Rodrigues(rv[0])
    return K, dist.ravel(), R_cw.T, -R_cw.T @ tv[0].ravel(), (cam.width_px, cam.height_px)


# -- labels -----------------------------------------------------------------------------------------
def evaluate_labels(root: Path, calib_path: Path) -> dict:
    frame_worker()
    calib = load_calibration(calib_path)
    rows = []
    label_s = 0.0
    cams = None
    for name in CARDS:
        card = load_card(name)
        period = 2 * math.pi / symmetry_order(footprint_m(card.push_object))
        for path in find_episodes(root / name):
            t0 = time.perf_counter()
            lab = label_episode(path, calib)
            label_s += time.perf_counter() - t0
            with open_episode(path) as ep:
                cams = cams or (fitted_camera(calib, ep.header.camera), exact_camera(ep.header.camera))
                base, exact = Baseline(card, cams[0]), Baseline(card, cams[1])
                images = [f.image.decode() for f in ep.frames()]
            a = lab.arrays
            for t, img in enumerate(images):
                truth = a[schema.SIM_POSE][t].astype(np.float64)
                pose = a[schema.POSE][t].astype(np.float64)
                b, x = base.pose(img), exact.pose(img)
                rows.append({
                    "exact_mm": float(np.linalg.norm(x[:2] - truth[:2]) * 1e3) if x is not None else math.nan,
                    "card": name, "ok": bool(a[schema.OK][t, 0]),
                    "mm": float(np.linalg.norm(pose[:2] - truth[:2]) * 1e3),
                    "deg": float(abs(wrap_angle(pose[2] - truth[2], period)) * 180 / math.pi),
                    "base_mm": float(np.linalg.norm(b[:2] - truth[:2]) * 1e3) if b is not None else math.nan,
                    "base_deg": float(abs(wrap_angle(b[2] - truth[2], period)) * 180 / math.pi)
                    if b is not None else math.nan})
    return {"rows": rows, "label_s": label_s}


def labelled(root: Path, calib: Path, episodes: int) -> list[Path]:
    """Each card's ``episodes`` episodes labelled into a dataset (cached beside them)."""
    from gripflow.collectors.run import collect
    from gripflow.labelers.push.episode import LABELLER_VERSION
    from gripflow.labelers.run import label_directory

    out = []
    for i, name in enumerate(CARDS):
        raw, ds = root / name, root / f"{name}-ds"
        stamp = root / f"{name}-ds.labeller"
        s = collect(load_card(name), raw, episodes=episodes, seed=500 + i, workers=2)
        if s.recorded or not ds.exists() or not stamp.exists() or stamp.read_text() != LABELLER_VERSION:
            label_directory(raw, calib, ds, workers=2, overwrite=True)
            stamp.write_text(LABELLER_VERSION)
        out.append(ds)
    return out


def evaluate_models(datasets: list[Path], root: Path, minutes: float) -> dict:
    from gripflow.loaders.push.windows import load_push_data
    from gripflow.models.push.evaluate import evaluate_push
    from gripflow.models.push.train import PushTrainSettings, train_push

    data = load_push_data(datasets)
    t0 = time.perf_counter()
    r = train_push(datasets, root / "run-all", settings=PushTrainSettings(minutes=minutes), overwrite=True)
    train_min = (time.perf_counter() - t0) / 60
    ev = evaluate_push(root / "run-all", datasets, data=data)
    mm, deg = ev.errors["mm"], ev.errors["deg"]
    out = {"train_steps": r.train_steps, "train_minutes": train_min, "heldout_windows": ev.windows,
           **{f"{m}_h10_error_mm": mm[m][9] for m in ("analytic", "learned", "hybrid", "physics", "static")},
           **{f"{m}_h10_error_deg": deg[m][9] for m in ("analytic", "learned", "hybrid", "physics")},
           "best_model": ev.best(10),
           # the trained networks alone (the physics model needs no training run), for comparison with before
           "networks_h10_ratio": ev.networks_ratio(10),
           "nmse_h10": {m: ev.errors["nmse"][m][9] for m in ev.errors["nmse"]},
           "best_model_h10_ratio": ev.ratio(10), "table": ev.table()}
    folds = {}
    for held in CARDS:
        kept = [c for c in CARDS if c != held]
        train_push(datasets, root / f"run-no-{held}", settings=PushTrainSettings(minutes=minutes / 2), overwrite=True,
                   cards=kept)
        e = evaluate_push(root / f"run-no-{held}", datasets, split="all", cards=[held], data=data)
        folds[held] = {"ratio": e.ratio(10), "networks_ratio": e.networks_ratio(10), "best": e.best(10),
                       **{f"{m}_mm": e.errors["mm"][m][9] for m in ("analytic", "learned", "hybrid", "physics")}}
    out["heldout_shape_h10_ratio"] = float(np.mean([f["ratio"] for f in folds.values()]))
    out["heldout_shape_by_card"] = folds
    return out


def evaluate_targets(run_dir: Path, calib_path: Path, pairs: int, model: str) -> dict:
    """``pairs`` start/target pairs (the cards in turn), each run 120 s by the MPC pusher (the run's ``model``)
    and by the straight-line heuristic, both seeing only what the labeller's pose fit finds in the image."""
    from gripflow.collectors.push.target import TargetCell, run_to_target, sample_start_target
    from gripflow.labelers.push.episode import PushParams, fit_frame
    from gripflow.loaders.push.windows import PushMeta
    from gripflow.models.push.evaluate import load_push_run, net_twist_fn
    from gripflow.models.push.mpc import MPCPusher, StraightLinePusher

    frame_worker()
    calib = load_calibration(calib_path)
    _, learned, hybrid = load_push_run(run_dir)
    net = {"learned": learned, "hybrid": hybrid}[model]
    rows = []
    for i in range(pairs):
        name = CARDS[i % len(CARDS)]
        card = load_card(name)
        meta, params = PushMeta.from_card(card), PushParams.from_card(card)
        start, target = sample_start_target(card, np.random.default_rng([7, i]))
        state = {"hint": None}

        def detect(image):
            fit, reason = fit_frame(image, params, calib, state["hint"])
            if fit is None or reason:
                return None
            state["hint"] = fit.pose[2] if np.isfinite(fit.pose[2]) else None
            return fit.pose

        row = {"card": name}
        for label, pusher in (("mpc", MPCPusher(meta, name, lambda w: net_twist_fn(net, w, {name: meta}))),
                              ("baseline", StraightLinePusher(meta))):
            state["hint"] = None
            with TargetCell(card, 40, i, start) as cell:
                r = run_to_target(cell, target, pusher, detect)
            row[label] = {"score": r.score, "late_iou": r.late_iou, "pushes": r.pushes, "final_mm": r.final_error_mm,
                          "violation": r.violation}
        rows.append(row)
        print(f"  pair {i:2d} {name:14s} mpc {row['mpc']['score']:6.1f} (late IoU {row['mpc']['late_iou']:.2f}, "
              f"{row['mpc']['pushes']} pushes)   baseline {row['baseline']['score']:6.1f} "
              f"(late IoU {row['baseline']['late_iou']:.2f})", file=sys.stderr)
    mean = lambda who, key: float(np.mean([r[who][key] for r in rows]))  # noqa: E731
    return {"rgmc_score_mpc": mean("mpc", "score"), "rgmc_score_baseline": mean("baseline", "score"),
            "rgmc_late_iou_mpc": mean("mpc", "late_iou"), "rgmc_late_iou_baseline": mean("baseline", "late_iou"),
            "rgmc_score_ratio": mean("mpc", "score") / max(mean("baseline", "score"), 1e-9),
            "rgmc_model": model, "rgmc_pairs": rows,
            # runs whose cell broke a validity check (an object jammed or driven into a wall): counted, not hidden
            "rgmc_violations_mpc": sum(bool(r["mpc"]["violation"]) for r in rows),
            "rgmc_violations_baseline": sum(bool(r["baseline"]["violation"]) for r in rows)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=6, help="episodes per card (cached in .bench/push/)")
    parser.add_argument("--pace-episodes", type=int, default=3, help="episodes per card collected for the pace")
    parser.add_argument("--model-episodes", type=int, default=24, help="episodes per card for the push models")
    parser.add_argument("--minutes", type=float, default=3.0, help="training budget of the push models")
    parser.add_argument("--pairs", type=int, default=20, help="start/target pairs for push-to-target")
    parser.add_argument("--json", help="write the summary here")
    args = parser.parse_args(argv)
    data = make_data(CACHE / f"e{args.episodes}", args.episodes)
    res = evaluate_labels(CACHE / f"e{args.episodes}", data["calibration"])
    rows = res["rows"]
    ok = [r for r in rows if r["ok"]]
    deg = [r["deg"] for r in ok if np.isfinite(r["deg"])]
    base = [r for r in ok if np.isfinite(r["base_mm"])]
    datasets = labelled(CACHE / f"m{args.model_episodes}", data["calibration"], args.model_episodes)
    models = evaluate_models(datasets, CACHE / f"m{args.model_episodes}", args.minutes)
    best = "hybrid" if models["hybrid_h10_error_mm"] <= models["learned_h10_error_mm"] else "learned"
    targets = evaluate_targets(CACHE / f"m{args.model_episodes}" / "run-all", data["calibration"], args.pairs, best)
    pace = measure_pace(args.pace_episodes)
    robot = sum(p["robot_time_s"] for p in pace.values())
    wall = sum(p["wall_s"] for p in pace.values())
    summary = {
        "frames": len(rows), "unflagged_share": len(ok) / len(rows),
        "pose_error_mm_mean": float(np.mean([r["mm"] for r in ok])),
        "pose_error_mm_p95": float(np.percentile([r["mm"] for r in ok], 95)),
        "pose_error_deg_mean": float(np.mean(deg)),
        "pose_error_deg_p95": float(np.percentile(deg, 95)),
        "pose_error_mm_by_card": {c: float(np.mean([r["mm"] for r in ok if r["card"] == c])) for c in CARDS},
        "baseline_pose_error_mm_mean": float(np.mean([r["base_mm"] for r in base])),
        "baseline_pose_error_deg_mean": float(np.nanmean([r["base_deg"] for r in base])),
        "baseline_found_share": len(base) / max(len(ok), 1),
        "baseline_exact_camera_pose_error_mm_mean": float(np.nanmean([r["exact_mm"] for r in base])),
        "label_frames_per_s_per_core": len(rows) / res["label_s"],
        "pace_per_core": robot / wall, "pace_by_card": {c: p["pace"] for c, p in pace.items()},
        **{k: v for k, v in models.items() if k != "table"},
        **targets,
    }
    print(f"{len(rows)} frames, {len(ok)} unflagged ({summary['unflagged_share']:.1%}; target >= 95%)")
    print(f"pose error {summary['pose_error_mm_mean']:.3f} mm (p95 {summary['pose_error_mm_p95']:.3f}), "
          f"{summary['pose_error_deg_mean']:.3f} deg (p95 {summary['pose_error_deg_p95']:.3f}); targets <= 0.3 mm, "
          f"<= 0.5 deg")
    print(f"evaluator's method (HSV, contour, 5 deg templates, ECC): {summary['baseline_pose_error_mm_mean']:.3f} mm, "
          f"{summary['baseline_pose_error_deg_mean']:.3f} deg, with a camera fitted to the same cube grid "
          f"({summary['baseline_exact_camera_pose_error_mm_mean']:.3f} mm given the simulator's exact camera)")
    print(f"labelling {summary['label_frames_per_s_per_core']:.0f} frames/s per core")
    print(models["table"])
    print(f"h10: learned {models['learned_h10_error_mm']:.2f} mm, hybrid {models['hybrid_h10_error_mm']:.2f}, physics "
          f"{models['physics_h10_error_mm']:.2f}, analytic {models['analytic_h10_error_mm']:.2f}, static "
          f"{models['static_h10_error_mm']:.2f}; best ({models['best_model']}) / analytic "
          f"{models['best_model_h10_ratio']:.3f} (target <= 0.5; trained {models['train_minutes']:.1f} min on "
          f"{models['train_steps']} steps)")
    print(f"held-out shape: best / analytic {models['heldout_shape_h10_ratio']:.3f} (target <= 0.8): "
          + ", ".join(f"{c} {f['ratio']:.2f} ({f['best']})" for c, f in models["heldout_shape_by_card"].items()))
    print(f"the trained networks alone: best / analytic {models['networks_h10_ratio']:.3f}")
    print(f"push to target ({args.pairs} pairs, {targets['rgmc_model']} model): MPC {targets['rgmc_score_mpc']:.1f}, "
          f"straight line {targets['rgmc_score_baseline']:.1f} (ratio {targets['rgmc_score_ratio']:.2f}, target >= 1.5); "
          f"mean IoU over the last 60 s: MPC {targets['rgmc_late_iou_mpc']:.2f} (target >= 0.8), "
          f"straight line {targets['rgmc_late_iou_baseline']:.2f}")
    print(f"pace {summary['pace_per_core']:.0f}x per core (target >= 300): "
          + ", ".join(f"{c} {p:.0f}x" for c, p in summary["pace_by_card"].items()))
    write_summary(args.json, summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
