"""The ``gripflow`` command line's arguments: every command, option and help text (argparse only).

Kept apart from :mod:`gripflow.cli`, which runs the commands, so that each file has one purpose.
"""

from __future__ import annotations

import argparse
import math
import os

from gripflow import __version__
from gripflow.models.spec import model_specs

__all__ = ["build_parser"]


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


class _Parser(argparse.ArgumentParser):
    """An argument parser whose mistakes are one line on stderr (exit 2), pointing at ``--help``."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _whole(lo: int, hi: int | None = None):
    """An argparse type: a whole number in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be {'at least ' + str(lo) if hi is None else f'from {lo} to {hi}'}"
                                             f", got {value}")
        return value
    parse.__name__ = "whole number"
    return parse


def _real(lo: float, hi: float | None = None, *, above: bool = False):
    """An argparse type: a finite number, at least ``lo`` (above it with ``above``) and at most ``hi``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        low_ok = value > lo if above else value >= lo
        if not math.isfinite(value) or not low_ok or (hi is not None and value > hi):
            bound = f"{'above' if above else 'at least'} {lo:g}" + (f" and at most {hi:g}" if hi is not None else "")
            raise argparse.ArgumentTypeError(f"must be a finite number {bound}, got {text}")
        return value
    parse.__name__ = "number"
    return parse


_count = _whole(1)
_seed = _whole(0, 2 ** 63 - 1)
_port = _whole(0, 65535)


def usable_cores() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _run_options(p: argparse.ArgumentParser, verb: str, *, all_cores: bool = False) -> None:
    """--workers, --backend and --address, shared by the commands that run one task per episode."""
    default = min(usable_cores(), 1024) if all_cores else 1
    p.add_argument("--workers", type=_whole(1, 1024), default=default, metavar="K",
                   help=f"episodes {verb} in parallel, one core each (default "
                        f"{'the cores this machine lets it use: ' if all_cores else ''}{default})")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or Ray tasks (one per episode, retried when a worker dies)")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster to join (e.g. 'auto'); default starts a local one")


def _overwrite(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--overwrite", action="store_true",
                   help=f"replace {what}; only a gripflow output of that kind is ever removed, never an input")


def _quiet(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _train_options(p: argparse.ArgumentParser, defaults=()) -> None:
    """The budget, optimiser and split every model's training takes (``defaults``: the model's own)."""
    d = {"minutes": 3.0, "epochs": 1000, "batch_size": 256, "lr": 1e-3, "val_share": 0.2, **dict(defaults)}
    own = dict(defaults)
    p.add_argument("--minutes", type=_real(0.0), default=d["minutes"], metavar="M",
                   help=f"wall-time budget (default {d['minutes']:g})")
    p.add_argument("--epochs", type=_count, default=d["epochs"], metavar="E",
                   help=f"at most this many passes (default {d['epochs']})")
    p.add_argument("--batch-size", type=_count, default=d["batch_size"], metavar="B",
                   help=f"examples per step (default {d['batch_size']})")
    p.add_argument("--lr", type=_real(0.0, above=True), default=d["lr"],
                   help=f"learning rate (default {d['lr']:g}{'' if 'lr' in own else ', Adam, cosine-decayed'})")
    p.add_argument("--val-share", type=_real(0.0, 1.0), default=d["val_share"], metavar="S",
                   help=f"share held out (default {d['val_share']:g})")
    p.add_argument("--seed", type=_seed, default=0, metavar="S", help="split and initialisation seed")


def _model_option(p: argparse.ArgumentParser, o) -> None:
    """One of a model's own options (:class:`gripflow.models.spec.Option`) as an argument."""
    if o.kind == "flag":
        p.add_argument(o.flag, dest=o.dest, action="store_true", help=o.help)
        return
    if o.kind == "int":
        kind = _whole(int(o.lo) if o.lo is not None else -2 ** 63, int(o.hi) if o.hi is not None else None)
    else:
        kind = _real(o.lo if o.lo is not None else -math.inf, o.hi, above=o.above)
    p.add_argument(o.flag, dest=o.dest, type=kind, default=o.default, metavar=o.metavar, help=o.help)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gripflow", description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gripflow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    c = sub.add_parser("collect", help="record simulated episodes of a card to MCAP",
                       description="Record episodes of a dataset card into DIR (manifest.json, episodes/*.mcap). "
                                   "Re-running the same command resumes: finished episodes are skipped and "
                                   "partial files from a crash are removed. The same card, seed and episode "
                                   "index always give the same data.")
    c.add_argument("card", metavar="CARD", help="a shipped card name (see `gripflow cards`) or a path to a .toml card")
    c.add_argument("--episodes", type=_whole(1, 1_000_000), required=True, metavar="N",
                   help="episodes the collection should hold (1 to 1,000,000)")
    c.add_argument("--out", required=True, metavar="DIR", help="collection directory (shared storage for Ray)")
    c.add_argument("--seed", type=_seed, default=0, metavar="S", help="run seed, 0 to 2**63 - 1 (default 0)")
    _run_options(c, "recorded")
    _overwrite(c, "an existing collection of another card or seed (its manifest and episode files)")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a card value, e.g. --set episode.waypoints_max=20 (repeatable)")
    _quiet(c)

    k = sub.add_parser("cards", help="list the task kinds and the shipped cards, or show one card resolved",
                       description="Without NAME, list the task kinds (what each records, how it is labelled, "
                                   "its models) and the shipped cards. With NAME (or a path), print the card "
                                   "with every inherited value filled in.")
    k.add_argument("name", nargs="?", metavar="NAME")

    cal = sub.add_parser("calibrate", help="build a pixel-world calibration from a red-cube run",
                         description="Find the red cube in every frame of the calibration episodes in CALIB_DIR "
                                     "and write lookup tables both ways (world->pixel over the commanded grid, "
                                     "pixel->world over the found centroids), with leave-one-out residuals, "
                                     "coverage and a homography fitted to the same points for comparison.")
    cal.add_argument("calib_dir", metavar="CALIB_DIR", help="a collection of the calibration card (or .mcap files)")
    cal.add_argument("--out", required=True, metavar="CALIB_FILE", help="calibration file to write (JSON)")
    _overwrite(cal, "an existing CALIB_FILE (a gripflow calibration file)")

    lab = sub.add_parser("label", help="label raw episodes and write a LeRobot v3.0 dataset",
                         description="Segment the rope in every base image, find its red-taped tip, place ordered "
                                     "nodes along it, map them to the world through the calibration and flag "
                                     "doubtful frames with a reason; write the result as a LeRobot v3.0 dataset "
                                     "(video, state, nodes, grasped node, action, quality). Interrupted runs "
                                     "resume; a torn or foreign episode is reported by name and the rest go on.")
    lab.add_argument("raw_dir", metavar="RAW_DIR",
                     help="a collection directory, a folder of .mcap episodes, or a folder of images (needs --card)")
    lab.add_argument("--calibration", metavar="CALIB_FILE",
                     help="from `gripflow calibrate`; needed by tasks labelled in plate coordinates (rope)")
    lab.add_argument("--out", required=True, metavar="DATASET", help="dataset directory to create")
    lab.add_argument("--card", metavar="CARD", help="for a plain folder of images: the card of its camera and rope")
    lab.add_argument("--states", metavar="CSV", help="for a folder of images: gripper states, one row per image "
                                                     "(x_m, y_m, theta_rad, opening[, z_m, t_s])")
    lab.add_argument("--video-codec", choices=("av1", "h264"), default="av1",
                     help="the base camera's codec: av1 (default, as LeRobot's writer: SVT-AV1 preset 12, CRF 30, "
                          "a keyframe every 2 frames) or h264 (libx264 ultrafast, CRF 23, same keyframes: about 4x "
                          "faster to encode, 5x larger files). Each worker encodes its own episodes on its core; "
                          "the dataset writer only appends them")
    _run_options(lab, "labelled", all_cores=True)
    _overwrite(lab, "an existing DATASET (a gripflow dataset) and its label cache")
    _quiet(lab)

    i = sub.add_parser("info", help="summarise a collection directory or an episode file",
                       description="Summarise a collection (its manifest, checked against the episode files: "
                                   "missing, torn or foreign ones are named) or one episode file.")
    i.add_argument("path", metavar="PATH")
    i.add_argument("--check", action="store_true", help="exit with status 2 when any episode is missing or torn")

    specs = model_specs()
    listing = "\n".join(f"  {spec.kind:12s} {spec.name:12s} {spec.summary}" for spec in specs.values())
    tr = sub.add_parser("train", help="train a reference model on a LeRobot dataset",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description="Train a task's reference model on the train split of a dataset of that "
                                    "task, on the CPU, within a time budget.\n\nModels, by task:\n" + listing +
                                    "\n\n`gripflow train MODEL --help` gives a model's options.")
    models = tr.add_subparsers(dest="model", metavar="MODEL", required=True)
    for spec in specs.values():
        m = models.add_parser(spec.name, help=f"{spec.kind}: {spec.summary}", description=spec.description)
        m.add_argument("dataset", metavar="DATASET", help=f"a LeRobot v3.0 {spec.kind} dataset (from `gripflow label`)")
        m.add_argument("--out", required=True, metavar="RUN", help="run directory to write")
        for o in spec.options:
            _model_option(m, o)
        _train_options(m, spec.train_defaults)
        _overwrite(m, "an existing run (a gripflow training run)")
        _quiet(m)

    ev = sub.add_parser("eval", help="a trained model's error beside its baselines",
                        description="Print a trained model's error on the held-out episodes (the run's validation "
                                    "split when DATASET is the one it trained on, every episode otherwise) beside "
                                    "its task's baselines on the same windows. For graphdlo: the mean node error "
                                    "at every horizon k = 1..T in normalised units, mm and px, beside the static "
                                    "rope and the rigid follow (the rope moves rigidly with the gripper while "
                                    "grasped).")
    ev.add_argument("model", choices=tuple(specs), metavar="MODEL", help=", ".join(specs))
    ev.add_argument("run", metavar="RUN", help="a run directory from `gripflow train`")
    ev.add_argument("dataset", metavar="DATASET", help="a LeRobot v3.0 dataset of the model's task")
    ev.add_argument("--split", choices=("auto", "val", "all"), default="auto",
                    help="windows to evaluate on; for models run in an environment (bc): 'all' uses every object, "
                         "otherwise the held-out objects")
    ev.add_argument("--episodes", type=_whole(1, 100_000), metavar="N",
                    help="models run in an environment (bc): seeded episodes per policy (default 200, the seed's)")
    ev.add_argument("--seed", type=_seed, metavar="S",
                    help="models run in an environment (bc): the episodes' seed (default: a fixed one)")
    ev.add_argument("--json", metavar="PATH", help="also write the table as JSON (replaces only an earlier one)")

    v = sub.add_parser("view", help="look at an episode, a dataset or a model's predictions in Rerun",
                       description="Log PATH to Rerun: a raw MCAP episode (the recorded image bytes, simulator "
                                   "truth, gripper pose and command), a collection directory (its episode K), or a "
                                   "labelled LeRobot dataset (image, labelled nodes teal->gold by order, truth, "
                                   "grasped node, gripper axes, waypoint, quality flags and reasons, rope length, "
                                   "a plate view in mm). With --run, a model's predictions for t+1..t+T fade over "
                                   "the image beside the labelled rope at t+5 and t+10. Without a sink option the "
                                   "recording is saved beside PATH.")
    v.add_argument("path", metavar="PATH", help="an .mcap episode, a collection directory or a dataset")
    v.add_argument("--episode", type=_whole(0), metavar="K", help="episode to show (default the first)")
    v.add_argument("--run", metavar="RUN", help="a `gripflow train` run whose predictions to draw (datasets only)")
    sink = v.add_mutually_exclusive_group()
    sink.add_argument("--save", metavar="OUT.rrd", help="write a Rerun recording file")
    sink.add_argument("--spawn", action="store_true", help="open a native Rerun viewer")
    sink.add_argument("--serve", action="store_true", help="serve a web viewer (localhost only unless --bind)")
    v.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address --serve listens on (default 127.0.0.1; 0.0.0.0 exposes it to the network)")
    v.add_argument("--port", type=_port, default=9876, metavar="P",
                   help="gRPC port for --serve (default 9876; 0 picks a free one); a port in use is refused")
    v.add_argument("--web-port", type=_port, default=9090, metavar="P",
                   help="web viewer (HTTP) port for --serve (default 9090; 0 picks a free one)")

    st = sub.add_parser("stats", help="plots and a summary table of a labelled dataset",
                        description="Write PNG plots (rope length per rope, episode lengths, waypoints per episode, "
                                    "quality-flag reasons, node error against simulator truth when present) and "
                                    "summary.md into REPORT. Several datasets (one per rope) make one report with "
                                    "the ropes side by side, as the GraphDLO paper's Fig. 3.")
    st.add_argument("dataset", nargs="+", metavar="DATASET",
                    help="one or more LeRobot v3.0 datasets from `gripflow label` (e.g. one per rope)")
    st.add_argument("--out", required=True, metavar="REPORT",
                    help="directory for the report (new, empty, or an earlier report, which is replaced)")

    from gripflow.datasets.tasks import export_formats

    formats = export_formats()
    ex = sub.add_parser("export", help="write a labelled dataset in its field's own format",
                        description="Write a labelled dataset in the format its field's code already reads:\n\n"
                                    + "\n".join(f"  {name:10s} {kind} datasets: {text}"
                                                 for name, (kind, _, text) in formats.items()),
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    ex.add_argument("format", choices=sorted(formats), metavar="FORMAT", help=", ".join(sorted(formats)))
    ex.add_argument("dataset", metavar="DATASET", help="a LeRobot v3.0 dataset from `gripflow label`")
    ex.add_argument("--out", required=True, metavar="DIR",
                    help="directory to write (new, or an earlier export of this format with --overwrite)")
    ex.add_argument("--overwrite", action="store_true", help="replace an earlier export at --out")
    ex.add_argument("--quiet", action="store_true", help="no progress bar")

    from gripflow.datasets.tasks import TASKS

    tried = {k: t.trials[1] for k, t in TASKS.items() if t.trials}
    tri = sub.add_parser("trial", help="execute a labelled dataset's actions physically in the simulator",
                         description="Execute a sample of a labelled dataset's actions in PyBullet on the scenes they "
                                     "were labelled on, and record each as an episode with its outcome "
                                     "(OUT/episodes/, OUT/trials.csv):\n\n"
                                     + "\n".join(f"  {kind:10s} {text}" for kind, text in tried.items()),
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    tri.add_argument("dataset", metavar="DATASET", help="a LeRobot v3.0 dataset from `gripflow label`")
    tri.add_argument("--out", required=True, metavar="DIR", help="directory to write (new, or an earlier trial run "
                                                                 "with --overwrite)")
    tri.add_argument("--trials", type=_whole(1, 10_000_000), default=100, metavar="N",
                     help="actions to execute, drawn without replacement (default 100)")
    tri.add_argument("--seed", type=_whole(0, 2**63 - 1), default=0, metavar="S",
                     help="draws the sample and the execution error (default 0)")
    tri.add_argument("--sigma-mm", type=_real(0.0), default=5.0, metavar="MM",
                     help="execution error: the jaws' offset from the planned grasp, per axis (default 5, "
                          "Dex-Net's grasp pose noise)")
    tri.add_argument("--workers", type=_whole(1, 1024), default=usable_cores(), metavar="K",
                     help="trials at once (default: the cores this process may use)")
    tri.add_argument("--overwrite", action="store_true", help="replace an earlier trial run at --out")
    tri.add_argument("--quiet", action="store_true", help="no progress bar")

    srv = sub.add_parser("serve", help="serve a simulated workcell behind the CloudGripper platform's API",
                         description="Serve CARD's simulated cell with the CloudGripper platform's REST routes "
                                     "(/api/v1.1/robot/..., /api/v1.1/eval/...) and WebSocket "
                                     "(/api/v1.1/robot/ws), in the platform's JSON shapes and units, also under "
                                     "/ROBOT/api/... as the platform's gateway has them. Every request needs the "
                                     "key in its apiKey header (401 otherwise). env/reset starts the next "
                                     "episode (?episode=N: that one); episode i is what `gripflow collect "
                                     "--seed S` records as episode i. Push cards answer the evaluation routes "
                                     "with the RGMC 2026 score. gripflow's own side routes (/gripflow/v1/card, "
                                     "/gripflow/v1/truth) give the served card and the simulator's truth.")
    srv.add_argument("card", metavar="CARD", help="a shipped card name or a path to a .toml card "
                                                  "(rope, push or calibration)")
    srv.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                     help="override a card value (repeatable)")
    srv.add_argument("--seed", type=_seed, default=0, metavar="S", help="the episodes' seed (default 0)")
    srv.add_argument("--robot", default="robot1", metavar="NAME", help="the robot's name in /NAME/api/... "
                                                                        "(default robot1)")
    srv.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                     help="address to listen on (default 127.0.0.1, this machine only; 0.0.0.0 exposes it)")
    srv.add_argument("--port", type=_whole(0, 65535), default=8000, metavar="P",
                     help="TCP port (default 8000; 0 picks a free one)")
    srv.add_argument("--token-file", metavar="F",
                     help="a file holding the API key (default: the GRIPFLOW_API_KEY environment variable)")
    clock = srv.add_mutually_exclusive_group()
    clock.add_argument("--realtime", action="store_true",
                       help="the cell's clock follows the wall clock: moves take their real time")
    clock.add_argument("--as-fast-as-possible", action="store_true",
                       help="(default) a move's simulated time passes at once; camera frames are a frame apart")

    rec = sub.add_parser("record", help="record episodes from a CloudGripper (real, or gripflow serve) over its API",
                         description="Drive a CloudGripper robot (the platform's, or gripflow serve's) with a "
                                     "policy and write the episodes as `gripflow "
                                     "collect` does (DIR/manifest.json, DIR/episodes/*.mcap): base and top images "
                                     "with the server's times, the state, the commands. The WebSocket is used when "
                                     "the server offers it, REST otherwise; failed requests are retried with "
                                     "backoff. A lost connection or a server error ends the episode as "
                                     "interrupted, its frames kept; running the same command again resumes. The "
                                     "key is read from the environment variable --token-env names and never "
                                     "written anywhere. Policies: random-waypoints (the GraphDLO protocol of "
                                     "rope cards; it sees the rope through the camera with --calibration, or takes "
                                     "gripflow serve's truth with --with-truth), calibration-grid (the red-cube grid, for "
                                     "`gripflow calibrate`), replay:EPISODE.mcap (a recorded episode's poses), push-mpc (the "
                                     "competition's pushing task, scored by the server's evaluation), "
                                     "rope-shape-mpc (GraphDLO's planner towards --target; it sees the rope as "
                                     "random-waypoints does). When the camera cannot read a resting rope, "
                                     "random-waypoints plans from points along its mask, and rope-shape-mpc ends "
                                     "that episode as unseen; the run goes on.")
    rec.add_argument("--url", required=True, metavar="URL",
                     help="the server, e.g. https://cloudgripper.eecs.kth.se:8443 or http://127.0.0.1:8000")
    rec.add_argument("--robot", default="robot1", metavar="NAME", help="the robot, robot1 ... robot32 (default robot1)")
    rec.add_argument("--token-env", default="CLOUDGRIPPER_TOKEN", metavar="VAR",
                     help="environment variable holding the API key (default CLOUDGRIPPER_TOKEN)")
    rec.add_argument("--policy", required=True, metavar="POLICY",
                     help="random-waypoints, calibration-grid, replay:EPISODE.mcap, push-mpc or rope-shape-mpc")
    rec.add_argument("--episodes", type=_whole(1, 1_000_000), required=True, metavar="N",
                     help="episodes the collection should hold")
    rec.add_argument("--out", required=True, metavar="DIR", help="collection directory")
    rec.add_argument("--card", metavar="CARD",
                     help="the card describing the cell (default: the card gripflow serve serves; required for "
                          "a real robot)")
    rec.add_argument("--seed", type=_seed, default=None, metavar="S",
                     help="the policy's seed (default: gripflow serve's seed, else 0)")
    rec.add_argument("--with-truth", action="store_true",
                     help="also record the simulator's truth (/sim/ topics) from gripflow serve's side route")
    rec.add_argument("--calibration", metavar="CALIB_FILE",
                     help="the cell's calibration (from `gripflow calibrate`): push-mpc's pose fit, and the rope "
                          "policies' labeller in the loop (needed on a real cell)")
    rec.add_argument("--model", metavar="RUN",
                     help="push-mpc: 'analytic' (default) or a `gripflow train push` run; rope-shape-mpc: a "
                          "`gripflow train graphdlo` run")
    rec.add_argument("--target", metavar="NODES.npy", help="rope-shape-mpc: the target shape's nodes, (N, 2) metres")
    rec.add_argument("--moves", type=_whole(1, 1000), default=6, metavar="N",
                     help="rope-shape-mpc: grasp-and-drags per episode (default 6)")
    rec.add_argument("--search", choices=("targets", "cem"), default="targets",
                     help="rope-shape-mpc: 'targets' (default) scores each node's drag onto its own target by "
                          "GraphDLO and makes the best; 'cem' refines every node's drag end by a cross-entropy "
                          "search under the same score (docs/api.md compares the two)")
    rec.add_argument("--transport", choices=("auto", "ws", "rest"), default="auto",
                     help="auto (default): the WebSocket when offered, REST otherwise")
    rec.add_argument("--retries", type=_whole(0, 100), default=3, metavar="K",
                     help="attempts after a failed request before the episode is interrupted (default 3)")
    _overwrite(rec, "an existing collection of another card or seed")
    _quiet(rec)

    d = sub.add_parser("demo", help="collect, calibrate and label a small demo dataset and print a summary")
    d.add_argument("--out", default="demo", metavar="DIR", help="where to write it (default demo/)")
    d.add_argument("--episodes", type=_whole(1, 1000), default=2, metavar="N",
                   help="episodes per rope and push card (default 2)")
    d.add_argument("--workers", type=_whole(1, 1024), default=2, metavar="K", help="parallel episodes (default 2)")
    d.add_argument("--train-minutes", type=_real(0.0), default=2.0, metavar="M",
                   help="GraphDLO training budget on the rope-standard dataset (default 2)")
    d.add_argument("--train-episodes", type=_whole(1, 1000), default=10, metavar="N",
                   help="rope-standard episodes to collect for GraphDLO, a fifth held out (default 10)")
    return parser
