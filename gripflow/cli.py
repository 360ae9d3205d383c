"""The ``gripflow`` command: a thin shell over the library that maps errors to exit codes.

Heavy libraries (torch, rerun, ray, pybullet) are imported inside the commands
that need them, never at start-up.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gripflow import __version__
from gripflow.errors import GripflowError

EXIT_USER = 2
EXIT_INTERRUPTED = 130

_DESCRIPTION = """\
gripflow records, labels, loads and views robot interaction data.

Collect simulated CloudGripper-style rope episodes to MCAP:

  gripflow cards                                 list the shipped dataset cards
  gripflow collect rope-thin --episodes 10 --out data/thin
  gripflow collect calibration --episodes 1 --out data/calib
  gripflow calibrate data/calib --out data/calib.json
  gripflow label data/thin --calibration data/calib.json --out data/thin-lerobot
  gripflow info data/thin                        summarise a collection or an episode
"""


def _positive(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _run_options(p: argparse.ArgumentParser, verb: str) -> None:
    """--workers, --backend and --address, shared by the commands that run one task per episode."""
    p.add_argument("--workers", type=_positive, default=1, metavar="K", help=f"episodes {verb} in parallel (default 1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or Ray tasks (one per episode, retried when a worker dies)")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster to join (e.g. 'auto'); default starts a local one")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gripflow", description=_DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gripflow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    c = sub.add_parser("collect", help="record simulated episodes of a card to MCAP",
                       description="Record episodes of a dataset card into DIR (manifest.json, episodes/*.mcap). "
                                   "Re-running the same command resumes: finished episodes are skipped and "
                                   "partial files from a crash are removed. The same card, seed and episode "
                                   "index always give the same data.")
    c.add_argument("card", metavar="CARD", help="a shipped card name (see `gripflow cards`) or a path to a .toml card")
    c.add_argument("--episodes", type=_positive, required=True, metavar="N", help="episodes the collection should hold")
    c.add_argument("--out", required=True, metavar="DIR", help="collection directory (shared storage for Ray)")
    c.add_argument("--seed", type=_positive, default=0, metavar="S", help="run seed (default 0)")
    _run_options(c, "recorded")
    c.add_argument("--overwrite", action="store_true", help="replace an existing collection of another card or seed")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a card value, e.g. --set episode.waypoints_max=20 (repeatable)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")

    k = sub.add_parser("cards", help="list the shipped cards, or show one resolved",
                       description="Without NAME, list the shipped cards. With NAME (or a path), print the card "
                                   "with every inherited value filled in.")
    k.add_argument("name", nargs="?", metavar="NAME")

    cal = sub.add_parser("calibrate", help="build a pixel-world calibration from a red-cube run",
                         description="Find the red cube in every frame of the calibration episodes in CALIB_DIR "
                                     "and write lookup tables both ways (world->pixel over the commanded grid, "
                                     "pixel->world over the found centroids), with leave-one-out residuals, "
                                     "coverage and a homography fitted to the same points for comparison.")
    cal.add_argument("calib_dir", metavar="CALIB_DIR", help="a collection of the calibration card (or .mcap files)")
    cal.add_argument("--out", required=True, metavar="CALIB_FILE", help="calibration file to write (JSON)")
    cal.add_argument("--overwrite", action="store_true", help="replace an existing CALIB_FILE")

    lab = sub.add_parser("label", help="label raw episodes and write a LeRobot v3.0 dataset",
                         description="Segment the rope in every base image, find its red-taped tip, place ordered "
                                     "nodes along it, map them to the world through the calibration and flag "
                                     "doubtful frames with a reason; write the result as a LeRobot v3.0 dataset "
                                     "(video, state, nodes, grasped node, action, quality). Interrupted runs "
                                     "resume; a torn or foreign episode is reported by name and the rest go on.")
    lab.add_argument("raw_dir", metavar="RAW_DIR",
                     help="a collection directory, a folder of .mcap episodes, or a folder of images (needs --card)")
    lab.add_argument("--calibration", required=True, metavar="CALIB_FILE", help="from `gripflow calibrate`")
    lab.add_argument("--out", required=True, metavar="DATASET", help="dataset directory to create")
    lab.add_argument("--card", metavar="CARD", help="for a plain folder of images: the card of its camera and rope")
    lab.add_argument("--states", metavar="CSV", help="for a folder of images: gripper states, one row per image "
                                                     "(x_m, y_m, theta_rad, opening[, z_m, t_s])")
    _run_options(lab, "labelled")
    lab.add_argument("--overwrite", action="store_true", help="replace an existing DATASET")
    lab.add_argument("--quiet", action="store_true", help="no progress bar")

    i = sub.add_parser("info", help="summarise a collection directory or an episode file")
    i.add_argument("path", metavar="PATH")

    tr = sub.add_parser("train", help="train a reference model on a LeRobot dataset",
                        description="Train GraphDLO (rope dynamics: K-hop message passing on the node chain, then a "
                                    "two-hidden-layer MLP) on the train split of DATASET, on the CPU, within a "
                                    "time budget. RUN gets model.pt (state dict) and config.json (model config, "
                                    "dataset fingerprint, split, loss history), rewritten after every epoch.")
    tr.add_argument("model", choices=("graphdlo",), metavar="MODEL", help="graphdlo")
    tr.add_argument("dataset", metavar="DATASET", help="a LeRobot v3.0 dataset with rope nodes (from `gripflow label`)")
    tr.add_argument("--out", required=True, metavar="RUN", help="run directory to write")
    tr.add_argument("--horizon", type=_positive, default=10, metavar="T", help="steps predicted (default 10)")
    tr.add_argument("--minutes", type=float, default=3.0, metavar="M", help="wall-time budget (default 3)")
    tr.add_argument("--epochs", type=_positive, default=1000, metavar="E", help="at most this many passes")
    tr.add_argument("--batch-size", type=_positive, default=256, metavar="B", help="windows per step (default 256)")
    tr.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate, cosine-decayed (default 1e-3)")
    tr.add_argument("--hidden", type=_positive, default=256, metavar="H", help="hidden layer width (default 256)")
    tr.add_argument("--k-hops", type=_positive, default=3, metavar="K", help="message-passing hops (default 3)")
    tr.add_argument("--alpha", type=float, default=0.9, help="weight of MSE against cosine embedding (default 0.9)")
    tr.add_argument("--val-share", type=float, default=0.2, metavar="S", help="episodes held out (default 0.2)")
    tr.add_argument("--seed", type=_positive, default=0, metavar="S", help="split and initialisation seed")
    tr.add_argument("--overwrite", action="store_true", help="replace an existing run")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")

    ev = sub.add_parser("eval", help="per-horizon error of a trained model beside baselines",
                        description="Print the mean node error at every horizon k = 1..T on the held-out episodes "
                                    "(the run's validation split when DATASET is the one it trained on, every "
                                    "episode otherwise) in normalised units, mm and px, beside the static rope and "
                                    "the rigid follow (the rope moves rigidly with the gripper while grasped) on "
                                    "the same windows.")
    ev.add_argument("model", choices=("graphdlo",), metavar="MODEL", help="graphdlo")
    ev.add_argument("run", metavar="RUN", help="a run directory from `gripflow train`")
    ev.add_argument("dataset", metavar="DATASET", help="a LeRobot v3.0 dataset")
    ev.add_argument("--split", choices=("auto", "val", "all"), default="auto", help="windows to evaluate on")
    ev.add_argument("--json", metavar="PATH", help="also write the table as JSON")

    v = sub.add_parser("view", help="look at an episode, a dataset or a model's predictions in Rerun",
                       description="Log PATH to Rerun: a raw MCAP episode (the recorded image bytes, simulator "
                                   "truth, gripper pose and command), a collection directory (its episode K), or a "
                                   "labelled LeRobot dataset (image, labelled nodes teal->gold by order, truth, "
                                   "grasped node, gripper axes, waypoint, quality flags and reasons, rope length, "
                                   "a plate view in mm). With --run, a model's predictions for t+1..t+T fade over "
                                   "the image beside the labelled rope at t+5 and t+10. Without a sink option the "
                                   "recording is saved beside PATH.")
    v.add_argument("path", metavar="PATH", help="an .mcap episode, a collection directory or a dataset")
    v.add_argument("--episode", type=_positive, metavar="K", help="episode to show (default the first)")
    v.add_argument("--run", metavar="RUN", help="a `gripflow train` run whose predictions to draw (datasets only)")
    sink = v.add_mutually_exclusive_group()
    sink.add_argument("--save", metavar="OUT.rrd", help="write a Rerun recording file")
    sink.add_argument("--spawn", action="store_true", help="open a native Rerun viewer")
    sink.add_argument("--serve", action="store_true", help="serve a web viewer (localhost only unless --bind)")
    v.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address --serve listens on (default 127.0.0.1; 0.0.0.0 exposes it to the network)")
    v.add_argument("--port", type=_positive, default=9876, metavar="P", help="gRPC port for --serve (default 9876)")

    st = sub.add_parser("stats", help="plots and a summary table of a labelled dataset",
                        description="Write PNG plots (rope length per rope, episode lengths, waypoints per episode, "
                                    "quality-flag reasons, node error against simulator truth when present) and "
                                    "summary.md into REPORT. Several datasets (one per rope) make one report with "
                                    "the ropes side by side, as the GraphDLO paper's Fig. 3.")
    st.add_argument("dataset", nargs="+", metavar="DATASET",
                    help="one or more LeRobot v3.0 datasets from `gripflow label` (e.g. one per rope)")
    st.add_argument("--out", required=True, metavar="REPORT", help="directory for the report")

    d = sub.add_parser("demo", help="collect, calibrate and label a small demo dataset and print a summary")
    d.add_argument("--out", default="demo", metavar="DIR", help="where to write it (default demo/)")
    d.add_argument("--episodes", type=_positive, default=2, metavar="N", help="episodes per rope card (default 2)")
    d.add_argument("--workers", type=_positive, default=2, metavar="K", help="parallel episodes (default 2)")
    d.add_argument("--train-minutes", type=float, default=2.0, metavar="M",
                   help="GraphDLO training budget on the rope-standard dataset (default 2)")
    return parser


def _progress_bar(label: str, quiet: bool):
    """A progress callback for :func:`gripflow.collectors.run.collect` showing episodes, frames and pace."""
    state = {"bar": None, "frames": 0, "robot_s": 0.0, "t0": time.perf_counter()}

    def update(result, done, total):
        if quiet:
            return
        from tqdm import tqdm

        if state["bar"] is None:
            state["bar"] = tqdm(total=total, desc=label, unit="ep", file=sys.stderr, dynamic_ncols=True)
            return
        state["frames"] += result.frames
        state["robot_s"] += result.robot_time_s
        wall = time.perf_counter() - state["t0"]
        state["bar"].set_postfix(frames=state["frames"], pace=f"{state['robot_s'] / max(wall, 1e-9):.0f}x")
        state["bar"].update(1)
        if done == total:
            state["bar"].close()

    return update


def _print_summary(summary) -> None:
    print(f"{summary.out_dir}: {summary.episodes} episodes ({summary.recorded} recorded now, {summary.skipped} kept), "
          f"{summary.frames} frames, {summary.robot_time_s / 3600:.2f} h robot time in {summary.wall_s:.1f} s "
          f"(pace {summary.pace:.0f}x), {summary.unphysical} marked unphysical")


def _cmd_collect(args) -> int:
    from gripflow.collectors.run import collect
    from gripflow.datasets.card import load_card

    card = load_card(args.card, overrides=args.overrides)
    summary = collect(card, args.out, episodes=args.episodes, seed=args.seed, workers=args.workers,
                      backend=args.backend, address=args.address, overwrite=args.overwrite,
                      progress=_progress_bar(card.name, args.quiet))
    _print_summary(summary)
    return 0


def _cmd_cards(args) -> int:
    import json

    from gripflow.datasets.card import card_to_dict, known_cards, load_card

    if args.name is None:
        for name in known_cards():
            card = load_card(name)
            print(f"{name:16s} {card.kind:12s} {card.description}")
        return 0
    print(json.dumps(card_to_dict(load_card(args.name)), indent=2))
    return 0


def _cmd_calibrate(args) -> int:
    from gripflow.errors import OutputError
    from gripflow.labelers.calibrate import calibrate_directory

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise OutputError(f"{out}: exists; pass --overwrite to replace it")
    calib = calibrate_directory(args.calib_dir)
    calib.save(out)
    r = calib.residuals
    print(f"{out}: {r['points']} of {r['frames']} grid points accepted ({len(calib.rejected)} frames rejected); "
          f"leave-one-out pixel->world {r['loo_mm_rms']:.3f} mm RMS (max {r['loo_mm_max']:.3f}), "
          f"world->pixel {r['loo_px_rms']:.3f} px RMS; homography {r['homography_mm_rms']:.3f} mm RMS")
    for index, reason in calib.rejected[:10]:
        print(f"  rejected {reason}")
    return 0


def _cmd_label(args) -> int:
    from gripflow.labelers.run import label_directory

    bar = {}

    def progress(done, total):
        if args.quiet:
            return
        from tqdm import tqdm

        if "bar" not in bar:
            bar["bar"] = tqdm(total=total, desc="label", unit="ep", file=sys.stderr, dynamic_ncols=True)
        bar["bar"].update(1)
        if done == total:
            bar["bar"].close()

    card = None
    if args.card:
        from gripflow.datasets.card import load_card

        card = load_card(args.card)
    s = label_directory(args.raw_dir, args.calibration, args.out, workers=args.workers, backend=args.backend,
                        address=args.address, overwrite=args.overwrite, progress=progress, card=card,
                        states_csv=args.states)
    print(f"{s.out}: {s.episodes} episodes, {s.frames} frames, {s.flagged} flagged ({s.flagged_share:.1%})")
    for reason, share in s.reasons.items():
        print(f"  {share:6.1%}  {reason}")
    for card, d in s.length_px.items():
        print(f"  rope length {card}: {d['mean']:.1f} +- {d['std']:.1f} px (5-95%: {d['p05']:.0f}-{d['p95']:.0f})")
    for path, error in s.failed.items():
        print(f"  not labelled: {error}", file=sys.stderr)
    return EXIT_USER if s.failed else 0


def _cmd_info(args) -> int:
    from gripflow.datasets.episode_reader import open_episode
    from gripflow.datasets.manifest import load_manifest

    path = Path(args.path)
    if path.is_dir():
        m = load_manifest(path)
        if m is None:
            raise GripflowError(f"{path}: no manifest.json; not a gripflow collection directory")
        frames = sum(e.frames for e in m.episodes)
        bad = [e for e in m.episodes if e.status != "ok"]
        print(f"{path}: card {m.card_name} ({m.workcell}), seed {m.seed}, {len(m.episodes)} episodes, {frames} frames, "
              f"{sum(e.robot_time_s for e in m.episodes) / 3600:.2f} h robot time, {len(bad)} unphysical")
        for e in bad:
            print(f"  episode {e.index}: {e.status}: {e.reason}")
        return 0
    with open_episode(path) as ep:
        h, s = ep.header, ep.summary
        print(f"{path}: {h.workcell} episode {h.episode_index} of card {h.card_name}, seed {h.seed}, {len(ep)} frames "
              f"at {h.fps} fps, status {s.status}{': ' + s.reason if s.reason else ''}")
        print("topics: " + ", ".join(ep.topics))
    return 0


def _cmd_train(args) -> int:
    from gripflow.models.graphdlo import GraphDLOConfig
    from gripflow.models.train import TrainSettings, train_graphdlo

    bar = {}

    def progress(epoch, steps, loss, elapsed_s, budget_s):
        if args.quiet:
            return
        from tqdm import tqdm

        if "bar" not in bar:
            bar["bar"] = tqdm(total=round(budget_s), desc="train graphdlo", unit="s", file=sys.stderr,
                              dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s {postfix}")
        b = bar["bar"]
        b.set_postfix(epoch=epoch, steps=steps, loss=f"{loss:.3g}")
        b.update(min(elapsed_s, budget_s) - b.n)

    try:
        config = GraphDLOConfig(horizon=args.horizon, hidden=args.hidden, k_hops=args.k_hops, alpha=args.alpha)
    except ValueError as exc:
        raise GripflowError(f"train graphdlo: {exc}") from None
    settings = TrainSettings(minutes=args.minutes, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                             seed=args.seed, val_share=args.val_share)
    r = train_graphdlo(args.dataset, args.out, config, settings, overwrite=args.overwrite, progress=progress)
    if "bar" in bar:
        bar["bar"].close()
    print(f"{r.run_dir}: {r.epochs} epochs, {r.steps} steps in {r.train_minutes:.1f} min on {r.train_windows} "
          f"windows; loss {r.final_loss:.3g}, held-out loss {r.val_loss:.3g} ({r.val_windows} windows)")
    print(f"Evaluate: gripflow eval graphdlo {r.run_dir} {args.dataset}")
    return 0


def _cmd_eval(args) -> int:
    import json

    from gripflow.models.evaluate import evaluate_graphdlo

    r = evaluate_graphdlo(args.run, args.dataset, split=args.split)
    print(f"{args.run} on {args.dataset} ({r.split}: {len(r.episodes)} episodes, {r.windows} windows): "
          f"mean node error per horizon")
    print(r.table())
    print(f"model / best baseline: h1 {r.ratio(1):.3f}, h{r.horizon} {r.ratio(r.horizon):.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(r.to_dict(), indent=2) + "\n")
    return 0


def _cmd_view(args) -> int:
    from gripflow.viz.rerun_view import view

    s = view(args.path, episode=args.episode, run=args.run, save=args.save, spawn=args.spawn, serve=args.serve,
             bind=args.bind, port=args.port)
    print(f"{s.path}: {s.kind} episode {s.episode}, {s.frames} frames, {len(s.entities)} entities"
          + (f" -> {s.saved}" if s.saved and not args.serve else ""))
    if s.saved and not args.serve and not args.spawn:
        print(f"Open it: rerun {s.saved}")
    return 0


def _cmd_stats(args) -> int:
    from gripflow.viz.stats import compute_stats, merge_stats, write_report

    s = merge_stats([compute_stats(d) for d in args.dataset])
    files = write_report(s, args.out)
    print(f"{args.out}: {len(files) - 1} plots and summary.md for {s.episodes} episodes, {s.frames} frames "
          f"({s.flagged / max(s.frames, 1):.1%} flagged)")
    return 0


def _cmd_demo(args) -> int:
    from gripflow.collectors.run import collect
    from gripflow.datasets.card import known_cards, load_card
    from gripflow.labelers.calibrate import calibrate_directory
    from gripflow.labelers.run import label_directory

    out = Path(args.out)
    rows = []
    t0 = time.perf_counter()
    for name in known_cards():
        card = load_card(name)
        n = 1 if card.kind == "calibration" else args.episodes
        s = collect(card, out / name, episodes=n, workers=args.workers, progress=_progress_bar(name, False))
        rows.append(s)
    wall = time.perf_counter() - t0
    print(f"\ngripflow demo: wrote {out}/")
    print(f"{'card':16s} {'episodes':>8s} {'frames':>7s} {'robot h':>8s} {'wall s':>7s} {'pace':>7s}  unphysical")
    for s in rows:
        print(f"{s.card_name:16s} {s.episodes:8d} {s.frames:7d} {s.robot_time_s / 3600:8.2f} {s.wall_s:7.1f} "
              f"{s.pace:6.0f}x  {s.unphysical}")
    frames = sum(s.frames for s in rows)
    robot = sum(s.robot_time_s for s in rows)
    print(f"{'total':16s} {sum(s.episodes for s in rows):8d} {frames:7d} {robot / 3600:8.2f} {wall:7.1f} "
          f"{robot / wall if wall else 0:6.0f}x")
    calib = calibrate_directory(out / "calibration")
    calib_file = calib.save(out / "calibration.json")
    r = calib.residuals
    print(f"\ncalibration: {calib_file} ({r['loo_mm_rms']:.3f} mm leave-one-out RMS, "
          f"homography {r['homography_mm_rms']:.3f} mm)")
    for name in known_cards():
        if name == "calibration":
            continue
        s = label_directory(out / name, calib_file, out / f"{name}-lerobot", workers=args.workers, overwrite=True)
        lengths = s.length_px.get(name, {})
        print(f"labelled:    {s.out} (LeRobot v3.0): {s.frames} frames, {s.flagged_share:.0%} flagged, "
              f"rope length {lengths.get('mean', float('nan')):.0f} +- {lengths.get('std', float('nan')):.0f} px")
    from gripflow.models.evaluate import evaluate_graphdlo
    from gripflow.models.graphdlo import GraphDLOConfig
    from gripflow.models.train import TrainSettings, train_graphdlo
    from gripflow.viz.rerun_view import view
    from gripflow.viz.stats import compute_stats, merge_stats, write_report

    dataset, run = out / "rope-standard-lerobot", out / "graphdlo-run"
    print(f"\ntraining GraphDLO on {dataset} for {args.train_minutes:g} min ...")
    r = train_graphdlo(dataset, run, GraphDLOConfig(horizon=10), TrainSettings(minutes=args.train_minutes),
                       overwrite=True)
    ev = evaluate_graphdlo(run, dataset)
    mm = ev.errors.get("mm", ev.errors["norm"])
    unit = "mm" if "mm" in ev.errors else "(normalised)"
    print(f"trained:     {run} ({r.epochs} epochs, {r.train_windows} windows); held-out node error at t+10: "
          f"model {mm['model'][-1]:.2f} {unit}, static rope {mm['static'][-1]:.2f}, rigid follow "
          f"{mm['rigid_follow'][-1]:.2f} (ratio to best baseline {ev.ratio(ev.horizon):.2f})")
    report = out / "report"
    ropes = [out / f"{n}-lerobot" for n in known_cards() if (out / f"{n}-lerobot").is_dir()]
    write_report(merge_stats([compute_stats(d) for d in ropes]), report)
    print(f"stats:       {report}/summary.md and plots")
    rrd = view(dataset, episode=ev.episodes[0] if ev.episodes else 0, run=str(run), save=str(out / "view.rrd"))
    print(f"view:        {rrd.saved} (rerun {rrd.saved})")
    print(f"\nNext: gripflow info {out}/rope-thin/episodes/episode_000000.mcap; "
          f"gripflow eval graphdlo {run} {dataset}; gripflow view {out}/rope-thin --spawn")
    return 0


_COMMANDS = {"collect": _cmd_collect, "cards": _cmd_cards, "calibrate": _cmd_calibrate, "label": _cmd_label,
             "info": _cmd_info, "train": _cmd_train, "view": _cmd_view, "stats": _cmd_stats,
             "eval": _cmd_eval, "demo": _cmd_demo}


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 2 user or data error, 130 interrupted)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USER
    try:
        return _COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print("gripflow: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except GripflowError as exc:
        from gripflow.collectors.run import CollectInterrupted

        print(f"gripflow: error: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED if isinstance(exc, CollectInterrupted) else EXIT_USER


if __name__ == "__main__":
    sys.exit(main())
