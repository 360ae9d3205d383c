"""``gripflow record``: episodes from any server that speaks the CloudGripper API, in ``collect``'s format.

Each episode starts with ``env/reset`` and follows a policy step by step: command a
pose, then fetch the base image (and the top one, when the card has that camera), the
state and, with ``--with-truth``, the simulator's truth from ``gripflow serve``'s side
route. Each step is one frame, stamped with the server's image time.

The collection directory is ``collect``'s (``manifest.json``, ``episodes/*.mcap``):
a re-run resumes, keeping finished episodes and recording again the ones a lost
connection or a server error ended as ``interrupted``. An interrupted episode is
still a finished, readable file; its summary says why it ended. The run stops at the
first interrupted episode and says how to resume; a request the server refuses (4xx) or
an answer it cannot read ends the episode as ``failed`` with the server's message. A rope
policy that sees through the camera and cannot plan from what it sees (``rope-shape-mpc`` on a
rope the labeller cannot read; ``random-waypoints`` only when not even the rope's mask shows)
ends the episode as ``unseen`` with the labeller's reason; it is kept, and the run goes on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from gripflow.collectors.record import versions
from gripflow.collectors.run import finished_episodes, prepare_collection
from gripflow.datasets.camera import CameraModel
from gripflow.datasets.card import card_to_dict
from gripflow.datasets.card_specs import OTHER_CAMERAS
from gripflow.datasets.cloudgripper import Normaliser
from gripflow.datasets.episode_writer import PARTIAL_SUFFIX, EpisodeWriter
from gripflow.datasets.frames import EpisodeHeader, EpisodeSummary, Image
from gripflow.datasets.layout import EPISODES_DIR, LOCK_NAME, MAX_EPISODES, episode_filename
from gripflow.datasets.lock import OutputLock
from gripflow.datasets.manifest import EpisodeEntry, write_manifest
from gripflow.datasets.outputs import writable_dir
from gripflow.errors import (ApiConnectionError, ApiFormatError, ApiRequestError, ApiServerError, CollectError,
                             CollectInterrupted, RopeUnseen)
from gripflow.robots.policies import Observation, Policy

__all__ = ["EpisodeRecord", "RecordSummary", "record", "recording_setup"]

INTERRUPTED = "interrupted"
FAILED = "failed"
UNSEEN = "unseen"


@dataclass(frozen=True)
class EpisodeRecord:
    """One recorded episode."""

    episode_index: int
    path: str
    frames: int
    status: str
    reason: str
    robot_time_s: float
    wall_s: float


@dataclass(frozen=True)
class RecordSummary:
    """What a recording run did."""

    out_dir: str
    card_name: str
    episodes: int  # episodes in the collection now
    recorded: int
    skipped: int
    frames: int
    interrupted: int
    unphysical: int
    wall_s: float
    transport: str
    unseen: int = 0  # episodes ended because the camera could not read the rope

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0


def _annotations(truth) -> dict:
    if truth is None:
        return {}
    out = {}
    if "rope/nodes_px" in truth:
        out["rope/nodes_px"] = truth["rope/nodes_px"]
    if "cube/centroid_px" in truth:
        out["cube/centroid_px"] = truth["cube/centroid_px"].reshape(1, 2)
    return out


def record_episode(client, card, policy: Policy, path: Path, *, seed: int, index: int, with_truth: bool,
                   workcell: str) -> EpisodeRecord:
    """Record episode ``index`` through ``client`` into ``path`` (written through a ``.partial``).

    A lost connection or a server error ends the episode as ``interrupted``, its reason in the
    summary; the frames before it stay in the finished file. A refused key ends the run.
    """
    norm = Normaliser.from_card(card)
    cameras = {name: CameraModel.from_spec(getattr(card, table)) for name, table in OTHER_CAMERAS.items()
               if name == "top" and getattr(card, table) is not None}
    header = EpisodeHeader(workcell=workcell, card_name=card.name, card=card_to_dict(card), seed=seed,
                           episode_index=index, fps=card.fps, camera=CameraModel.from_spec(card.camera),
                           versions=versions(), cameras=cameras)
    t_start = time.perf_counter()
    status, reason, bad = "ok", "", -1
    t_first = last_ns = None
    with EpisodeWriter(path, header) as writer:
        try:
            client.reset(episode=index)
            state, _ = client.state()
            obs = Observation(norm.state_from_json(state))
            if with_truth:
                t = client.truth()
                obs = replace(obs, truth=t["arrays"], violation=t["violation"])
            current = {"obs": obs}
            for step in policy.steps(card, seed, index, obs.state, lambda: current["obs"], client):
                g = step.target
                x, y = (min(max(v, 0.0), 1.0) for v in norm.to_norm(g.x_m, g.y_m))  # a node seen a hair past a wall
                client.move(x, y, g.z_m / norm.lift_m, math.degrees(g.theta_rad), g.opening)
                jpeg, t_img = client.image("base")
                others = {"top": Image("jpeg", client.image("top")[0])} if cameras else {}
                state, _ = client.state()
                obs = Observation(norm.state_from_json(state), jpeg=jpeg, t_s=t_img)
                if with_truth:
                    t = client.truth()
                    obs = replace(obs, truth=t["arrays"], violation=t["violation"])
                current["obs"] = obs
                t_first = t_img if t_first is None else t_first
                t_ns = int(round((t_img - t_first) * 1e9))
                t_ns = t_ns if last_ns is None or t_ns > last_ns else last_ns + 1  # strictly increasing log times
                last_ns = t_ns
                writer.write_frame(t_ns, jpeg, gripper=obs.state, command=step.command, sim=obs.truth or {},
                                   annotations_px=_annotations(obs.truth), images=others)
                if obs.violation:
                    status, reason, bad = "unphysical", obs.violation, writer.frames_written - 1
                    break
        except RopeUnseen as exc:  # the policy cannot plan from what the camera shows: the frames so far stand
            status, reason = UNSEEN, str(exc)
        except (ApiConnectionError, ApiServerError) as exc:  # the robot went away or kept failing: try again later
            status, reason = INTERRUPTED, str(exc)
        except (ApiRequestError, ApiFormatError) as exc:  # refused or not understood: the same again would fail
            status, reason = FAILED, str(exc)
        n = writer.frames_written
        robot_s = (last_ns / 1e9 + 1.0 / card.fps) if n else 0.0
        writer.summary = EpisodeSummary(frames=n, status=status, reason=reason, bad_frame=bad, robot_time_s=robot_s)
    return EpisodeRecord(index, str(path), n, status, reason, robot_s, time.perf_counter() - t_start)


def recording_setup(client, card_name: str | None, seed: int | None, *, with_truth: bool) -> tuple:
    """``(card, seed, workcell)`` of a recording: the served card and seed from ``gripflow serve``, or the
    ``card_name`` describing a real cell (its header's workcell then ``"real"``).

    The key and the robot are checked first, on the platform's own ``getState``.

    Raises
    ------
    CollectError
        A real cell without a card, ``--with-truth`` without gripflow serve, or a card or seed other than the
        served ones (the episodes would not be what the header says).
    """
    from gripflow.datasets.card import card_digest, card_from_dict, load_card

    client.state()
    served = client.served_card()
    url = client.url
    if served is None:
        if not card_name:
            raise CollectError(f"{url}: not a gripflow server, so the cell's card is unknown: pass --card (a "
                               "shipped card such as rope-standard, or your own .toml describing the cell)")
        if with_truth:
            raise CollectError(f"{url}: --with-truth needs gripflow serve (a real robot has no truth)")
        return load_card(card_name), 0 if seed is None else seed, "real"
    theirs = card_from_dict(served["card"], source=f"{url} (gripflow serve)")
    if card_name and card_digest(load_card(card_name)) != card_digest(theirs):
        raise CollectError(f"--card {card_name}: {url} serves card {theirs.name!r} with other values; leave "
                           "--card out to record the served card")
    if seed is not None and seed != int(served["seed"]):
        raise CollectError(f"--seed {seed}: {url} serves seed {served['seed']}; its episodes are that seed's: "
                           "leave --seed out")
    return theirs, int(served["seed"]), theirs.kind


def record(client, card, policy: Policy, out_dir: str | Path, *, episodes: int, seed: int = 0,
           with_truth: bool = False, workcell: str = "real", overwrite: bool = False,
           progress: Callable[[EpisodeRecord | None, int, int], None] | None = None) -> RecordSummary:
    """Record ``episodes`` episodes of ``policy`` through ``client`` into ``out_dir``, resuming.

    Parameters
    ----------
    client : RobotClient
    card : Card
        The cell's card: the served card (``gripflow serve``), or the one describing a real cell.
    policy : Policy
    out_dir : str or Path
    episodes : int
        Episodes the collection should hold.
    seed : int
        The run's seed (``gripflow serve``'s, so that its episodes are ``collect``'s).
    with_truth : bool
        Record ``/sim/`` truth from ``gripflow serve``'s side route.
    workcell : str
        The header's workcell: ``"real"`` for a real robot, the task's kind for ``gripflow serve``.
    progress : callable, optional
        ``progress(None, 0, total)`` first, then ``progress(episode, done, total)`` after each.

    Raises
    ------
    CollectError
        For bad arguments, a policy that cannot drive the card, or an interrupted episode (after
        writing it; the message says how to resume).
    ApiAuthError
        When the server refuses the key.
    """
    if not 1 <= episodes <= MAX_EPISODES:
        raise CollectError(f"--episodes must be between 1 and {MAX_EPISODES:,}, got {episodes}")
    policy.check(card, with_truth)
    out = writable_dir(out_dir)
    with OutputLock(out / LOCK_NAME, f"{out} (a collection)"):
        manifest = prepare_collection(out, card, seed, overwrite)
        entries = {i: e for i, e in finished_episodes(out, manifest, episodes).items()
                   if e.status not in (INTERRUPTED, FAILED)}
        write_manifest(out, replace(manifest, episodes=tuple(entries.values())))
        pending = [i for i in range(episodes) if i not in entries]
        if progress is not None:
            progress(None, 0, len(pending))
        t0 = time.perf_counter()
        frames = unphysical = interrupted = unseen = 0
        try:
            for done, index in enumerate(pending, start=1):
                path = out / episode_filename(index)
                rec = record_episode(client, card, policy, path, seed=seed, index=index, with_truth=with_truth,
                                     workcell=workcell)
                entries[index] = EpisodeEntry(index, seed, episode_filename(index), rec.frames, rec.status,
                                              rec.reason, rec.robot_time_s)
                write_manifest(out, replace(manifest, episodes=tuple(entries[i] for i in sorted(entries))))
                frames += rec.frames
                unphysical += rec.status == "unphysical"
                unseen += rec.status == UNSEEN
                if progress is not None:
                    progress(rec, done, len(pending))
                if rec.status in (INTERRUPTED, FAILED):
                    interrupted += 1
                    kept = sum(e.status not in (INTERRUPTED, FAILED) for e in entries.values())
                    then = ("run the same command again to resume" if rec.status == INTERRUPTED else
                            "the server refused a request: fix what it names, then run the same command again")
                    raise CollectError(f"episode {index} {'was interrupted' if rec.status == INTERRUPTED else 'failed'}"
                                       f" ({rec.reason}); its {rec.frames} frames are kept in {path}; {kept} of "
                                       f"{episodes} episodes are finished in {out}: {then}")
        except KeyboardInterrupt:
            for partial in (out / EPISODES_DIR).glob(f"episode_*{PARTIAL_SUFFIX}"):
                partial.unlink(missing_ok=True)
            raise CollectInterrupted(f"interrupted: {len(entries)} of {episodes} episodes are finished in {out}; "
                                     "run the same command again to resume") from None
    return RecordSummary(str(out), card.name, len(entries), len(pending), episodes - len(pending), frames,
                         interrupted, unphysical, time.perf_counter() - t0, client.transport, unseen)
