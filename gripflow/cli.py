"""The ``gripflow`` command: a thin shell over the library that maps errors to exit codes.

Heavy libraries (torch, rerun, ray, pybullet) are imported inside the commands
that need them, never at start-up.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from gripflow.cli_parser import build_parser as _parser
from gripflow.errors import GripflowError

EXIT_USER = 2
EXIT_INTERRUPTED = 130

def _progress_bar(label: str, quiet: bool):
    """A progress callback for :func:`gripflow.collectors.run.collect` (and ``record``) showing episodes, frames
    and pace."""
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


def _count_bar(label: str, unit: str, quiet: bool):
    """A ``progress(done, total)`` callback drawing a bar on stderr, unless ``quiet``."""
    bar = {}

    def progress(done, total):
        if quiet:
            return
        from tqdm import tqdm

        if "bar" not in bar:
            bar["bar"] = tqdm(total=total, desc=label, unit=unit, file=sys.stderr, dynamic_ncols=True)
        bar["bar"].update(1)
        if done == total:
            bar["bar"].close()

    return progress


def _notice(quiet: bool):
    """A callback printing one-off notices (such as compiling kernels) to stderr, unless ``quiet``."""
    def notice(message: str) -> None:
        if not quiet:
            print(message, file=sys.stderr, flush=True)
    return notice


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
                      progress=_progress_bar(card.name, args.quiet), notice=_notice(args.quiet))
    _print_summary(summary)
    return 0


def _cmd_cards(args) -> int:
    from gripflow.datasets.card import card_to_dict, known_cards, load_card
    from gripflow.datasets.tasks import TASKS
    from gripflow.models.spec import model_specs

    if args.name is None:
        cards = {name: load_card(name) for name in known_cards()}
        models = model_specs().values()
        print("kinds:")
        for t in TASKS.values():
            named = [m.name for m in models if m.kind == t.kind]
            then = (f"gripflow {t.labels}" if t.labels else "collect and view; no labeller yet") + \
                (f", then train {', '.join(named)}" if named else "")
            print(f"  {t.kind:14s} {t.summary} ({then})")
        print("cards:")
        width = max(14, *(len(n) for n in cards))  # the longest name sets the column, so none runs into its kind
        for name, card in cards.items():
            print(f"  {name:{width}s} {card.kind:12s} {card.description}")
        return 0
    print(json.dumps(card_to_dict(load_card(args.name)), indent=2))
    return 0


def _cmd_calibrate(args) -> int:
    from gripflow.datasets.outputs import check_file_output, check_not_input
    from gripflow.labelers.calibration.calibrate import calibrate_directory

    out = Path(args.out)
    check_not_input(out, [args.calib_dir])
    check_file_output(out, "calibration", overwrite=args.overwrite)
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

    progress = _count_bar("label", "ep", args.quiet)

    card = None
    if args.card:
        from gripflow.datasets.card import load_card
        from gripflow.datasets.outputs import check_not_input

        if Path(args.card).exists():
            check_not_input(args.out, [args.card])

        card = load_card(args.card)
    s = label_directory(args.raw_dir, args.calibration, args.out, workers=args.workers, backend=args.backend,
                        address=args.address, overwrite=args.overwrite, progress=progress, card=card,
                        states_csv=args.states, notice=_notice(args.quiet), video_codec=args.video_codec)
    print(f"{s.out}: {s.episodes} episodes, {s.frames} {s.rows}, {s.flagged} flagged ({s.flagged_share:.1%})")
    for reason, share in s.reasons.items():
        print(f"  {share:6.1%}  {reason}")
    for line in s.lines:
        print(f"  {line}")
    for path, error in s.failed.items():
        print(f"  not labelled: {error}", file=sys.stderr)
    return EXIT_USER if s.failed else 0


def _cmd_info(args) -> int:
    from gripflow.datasets.episode_reader import open_episode
    from gripflow.datasets.manifest import load_manifest, verify_collection

    path = Path(args.path)
    if path.is_dir():
        m = load_manifest(path)
        if m is None:
            raise GripflowError(f"{path}: no manifest.json; not a gripflow collection directory")
        frames = sum(e.frames for e in m.episodes)
        bad = [e for e in m.episodes if e.status != "ok"]
        counts = {}
        for e in bad:
            counts[e.status] = counts.get(e.status, 0) + 1
        ended = ", ".join(f"{n} {status}" for status, n in sorted(counts.items())) or "0 unphysical"
        print(f"{path}: card {m.card_name} ({m.workcell}), seed {m.seed}, {len(m.episodes)} episodes, {frames} frames, "
              f"{sum(e.robot_time_s for e in m.episodes) / 3600:.2f} h robot time, {ended}")
        for e in bad:
            print(f"  episode {e.index}: {e.status}: {e.reason}")
        problems = verify_collection(path, m)
        print(f"files: {len(problems)} problems" if problems else f"files: all {len(m.episodes)} episodes verified")
        for p in problems:
            print(f"  {p}")
        if problems and args.check:
            raise GripflowError(f"{path}: {len(problems)} problem{'s' if len(problems) > 1 else ''} with the "
                                "episode files (listed above): re-run the same `gripflow collect` to record "
                                "missing or torn episodes again; move foreign or unlisted files away")
        return 0
    with open_episode(path) as ep:
        h, s = ep.header, ep.summary
        print(f"{path}: {h.workcell} episode {h.episode_index} of card {h.card_name}, seed {h.seed}, {len(ep)} frames "
              f"at {h.fps} fps, status {s.status}{': ' + s.reason if s.reason else ''}")
        print("topics: " + ", ".join(ep.topics))
        if args.check and (len(ep) == 0 or len(ep) != s.frames):
            raise GripflowError(f"{path}: {len(ep)} image frames, its summary record says {s.frames}"
                                f"{' (no frames: only metadata)' if len(ep) == 0 else ''}; record it again")
    return 0


def _cmd_train(args) -> int:
    from gripflow.models.run import train_model
    from gripflow.models.spec import find_model

    bar = {}

    def progress(epoch, steps, loss, elapsed_s, budget_s):
        if args.quiet:
            return
        from tqdm import tqdm

        if "bar" not in bar:
            bar["bar"] = tqdm(total=round(budget_s), desc=f"train {args.model}", unit="s", file=sys.stderr,
                              dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s {postfix}")
        b = bar["bar"]
        b.set_postfix(epoch=epoch, steps=steps, loss=f"{loss:.3g}")
        b.update(min(elapsed_s, budget_s) - b.n)

    spec = find_model(args.model)
    options = {k: getattr(args, k) for k in ("minutes", "epochs", "batch_size", "lr", "seed", "val_share")}
    options.update({o.dest: getattr(args, o.dest) for o in spec.options})
    r = train_model(args.model, args.dataset, args.out, options, overwrite=args.overwrite, progress=progress)
    if "bar" in bar:
        bar["bar"].close()
    for line in r.describe():
        print(line)
    print(f"Evaluate: gripflow eval {args.model} {r.run_dir} {args.dataset}")
    return 0


def _cmd_eval(args) -> int:
    from gripflow.datasets.outputs import check_file_output, check_not_input
    from gripflow.models.run import evaluate_model

    if args.json:  # an earlier table is replaced, anything else refused
        check_not_input(args.json, [args.run, args.dataset], option="--json")
        check_file_output(args.json, "eval table", overwrite=True, option="--json")
    rollout = {k: v for k, v in (("episodes", args.episodes), ("seed", args.seed)) if v is not None}
    r = evaluate_model(args.model, args.run, args.dataset, split=args.split, **rollout)
    for line in r.describe():
        print(line)
    if args.json:
        Path(args.json).write_text(json.dumps(r.to_dict(), indent=2) + "\n")
    return 0


def _cmd_view(args) -> int:
    from gripflow.viz.rerun_view import view

    s = view(args.path, episode=args.episode, run=args.run, save=args.save, spawn=args.spawn, serve=args.serve,
             bind=args.bind, port=args.port, web_port=args.web_port)
    print(f"{s.path}: {s.kind} episode {s.episode}, {s.frames} frames, {len(s.entities)} entities"
          + (f" -> {s.saved}" if s.saved and not args.serve else ""))
    if s.saved and not args.serve and not args.spawn:
        print(f"Open it: rerun {s.saved}")
    return 0


def _cmd_stats(args) -> int:
    from gripflow.datasets.outputs import check_not_input
    from gripflow.viz.stats import compute_stats, merge_stats, write_report

    check_not_input(args.out, args.dataset)
    s = merge_stats([compute_stats(d) for d in args.dataset])
    files = write_report(s, args.out)
    print(f"{args.out}: {len(files) - 1} plots and summary.md for {s.episodes} episodes, {s.frames} "
          f"{getattr(s, 'rows', 'frames')} "
          f"({s.flagged / max(s.frames, 1):.1%} flagged)")
    return 0


def _cmd_export(args) -> int:
    from pathlib import Path

    from gripflow.datasets.lerobot_reader import read_dataset_kind
    from gripflow.datasets.outputs import check_not_input
    from gripflow.datasets.tasks import export_formats, resolve
    from gripflow.errors import DatasetError

    kind, target, _ = export_formats()[args.format]
    if not (Path(args.dataset) / "meta" / "info.json").is_file():
        raise DatasetError(f"{args.dataset}: not a LeRobot v3.0 dataset (no meta/info.json); export datasets made "
                           "by `gripflow label`")
    found = read_dataset_kind(args.dataset)
    if found != kind:
        raise DatasetError(f"{args.dataset}: a {found} dataset; {args.format} exports {kind} datasets")
    check_not_input(args.out, [args.dataset])
    written = resolve(target)(args.dataset, args.out, overwrite=args.overwrite,
                              progress=_count_bar(f"export {args.format}", "ep", args.quiet))
    print(f"{args.out}: {sum(written.values())} files ({', '.join(f'{k} {v}' for k, v in written.items())}) "
          f"in the {args.format} format")
    return 0


def _cmd_trial(args) -> int:
    from pathlib import Path

    from gripflow.datasets.lerobot_reader import read_dataset_kind
    from gripflow.datasets.outputs import check_not_input
    from gripflow.datasets.tasks import TASKS, resolve
    from gripflow.errors import DatasetError

    if not (Path(args.dataset) / "meta" / "info.json").is_file():
        raise DatasetError(f"{args.dataset}: not a LeRobot v3.0 dataset (no meta/info.json); trials run on "
                           "datasets made by `gripflow label`")
    kind = read_dataset_kind(args.dataset)
    t = TASKS.get(kind)
    if t is None or not t.trials:
        able = ", ".join(k for k, v in TASKS.items() if v.trials)
        raise DatasetError(f"{args.dataset}: a {kind} dataset; `gripflow trial` executes {able} datasets")
    check_not_input(args.out, [args.dataset])
    s = resolve(t.trials[0])(args.dataset, args.out, trials=args.trials, seed=args.seed,
                             sigma_m=args.sigma_mm / 1000.0, workers=args.workers, overwrite=args.overwrite,
                             progress=_count_bar("trial", "trial", args.quiet))
    print(f"{s.out}: {s.trials} trials, {s.successes} succeeded ({s.success_rate:.0%}); outcomes in {s.table}")
    return 0


API_KEY_ENV = "GRIPFLOW_API_KEY"


def _server_key(args) -> str:
    """The key ``gripflow serve`` checks: from --token-file, else the GRIPFLOW_API_KEY environment variable."""
    import os

    if args.token_file:
        path = Path(args.token_file)
        try:
            key = path.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise GripflowError(f"{path}: cannot read the key file ({getattr(exc, 'strerror', None) or exc})") \
                from None
        if not key:
            raise GripflowError(f"{path}: the key file is empty; write the API key into it")
        return key
    key = os.environ.get(API_KEY_ENV, "").strip()
    if not key:
        raise GripflowError(f"gripflow serve needs an API key: --token-file F (a file holding it) or the "
                            f"{API_KEY_ENV} environment variable")
    return key


def _cmd_serve(args) -> int:
    from gripflow.collectors.api.cells import make_live_cell
    from gripflow.collectors.api.host import CellHost
    from gripflow.collectors.api.server import run_server
    from gripflow.datasets.card import load_card

    card = load_card(args.card, overrides=args.overrides)
    key = _server_key(args)
    host = CellHost(card, args.seed, robot=args.robot, realtime=args.realtime, make_cell=make_live_cell)
    clock = "realtime" if args.realtime else "as fast as possible"

    def ready(url: str) -> None:
        print(f"serving {card.name} ({card.kind}, seed {args.seed}, {clock}) as {args.robot} at {url} "
              f"(REST {url}/api/v1.1/robot/..., WebSocket {url.replace('http', 'ws', 1)}/api/v1.1/robot/ws); "
              "Ctrl-C stops", file=sys.stderr, flush=True)

    if args.bind not in ("127.0.0.1", "localhost", "::1"):
        print(f"gripflow: warning: listening on {args.bind}: other machines can reach this server (the key "
              "still guards it)", file=sys.stderr)
    try:
        run_server(host, key, bind=args.bind, port=args.port, on_ready=ready)
    finally:
        host.close()
    return 0


def _cmd_record(args) -> int:
    import os

    from gripflow.robots.client import RobotClient
    from gripflow.robots.policies import make_policy
    from gripflow.robots.record import record, recording_setup

    token = os.environ.get(args.token_env, "").strip()
    if not token:
        raise GripflowError(f"--token-env {args.token_env}: that environment variable is not set or empty; "
                            f"export {args.token_env}=YOUR_KEY first (the key is never taken on the command line)")
    if not args.url.startswith(("http://", "https://")):
        raise GripflowError(f"--url {args.url}: give the server as http://HOST:PORT or https://HOST:PORT")
    policy = make_policy(args.policy, calibration=args.calibration, model=args.model, target=args.target,
                         moves=args.moves, search=args.search)
    with RobotClient(args.url, args.robot, token, transport=args.transport, retries=args.retries) as client:
        card, seed, workcell = recording_setup(client, args.card, args.seed, with_truth=args.with_truth)
        summary = record(client, card, policy, args.out, episodes=args.episodes, seed=seed,
                         with_truth=args.with_truth, workcell=workcell, overwrite=args.overwrite,
                         progress=_progress_bar(card.name, args.quiet))
    print(f"{summary.out_dir}: {summary.episodes} episodes ({summary.recorded} recorded now, {summary.skipped} "
          f"kept), {summary.frames} frames in {summary.wall_s:.1f} s ({summary.frames_per_s:.0f} frames/s over "
          f"{summary.transport}), {summary.unphysical} marked unphysical"
          + (f", {summary.unseen} ended unseen (the rope unreadable)" if summary.unseen else ""))
    return 0


def _cmd_demo(args) -> int:
    from gripflow.demo import run_demo

    run_demo(args.out, episodes=args.episodes, workers=args.workers, train_minutes=args.train_minutes,
             train_episodes=args.train_episodes, progress=lambda name: _progress_bar(name, False))
    return 0


_COMMANDS = {"collect": _cmd_collect, "cards": _cmd_cards, "calibrate": _cmd_calibrate, "label": _cmd_label,
             "info": _cmd_info, "train": _cmd_train, "view": _cmd_view, "stats": _cmd_stats,
             "eval": _cmd_eval, "export": _cmd_export, "trial": _cmd_trial, "demo": _cmd_demo, "serve": _cmd_serve,
             "record": _cmd_record}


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
        from gripflow.errors import CollectInterrupted

        print(f"gripflow: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INTERRUPTED if isinstance(exc, CollectInterrupted) else EXIT_USER
    except OSError as exc:  # a file system refusal nobody foresaw: still one line, never a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"gripflow: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USER


def _one_line(exc: Exception) -> str:
    """The error's message on one line (a library's multi-line text folded, ANSI colour codes dropped)."""
    import re

    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    return "; ".join(part.strip() for part in text.splitlines() if part.strip())


if __name__ == "__main__":
    sys.exit(main())
