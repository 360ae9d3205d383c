"""``gripflow record`` against ``gripflow serve`` over real HTTP and a real WebSocket on 127.0.0.1."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest

from gripflow.collectors.api.host import CellHost
from gripflow.collectors.api.server import ServerThread
from gripflow.collectors.run import collect
from gripflow.datasets import load_card
from gripflow.datasets.episode_reader import open_episode
from gripflow.datasets.manifest import load_manifest
from gripflow.errors import ApiAuthError, CollectError
from gripflow.robots.client import RobotClient
from gripflow.robots.policies import make_policy
from gripflow.robots.record import record

KEY = "rec-key-91c2e"


@pytest.fixture(scope="module")
def rope_collected(tmp_path_factory, small_rope_card):
    out = tmp_path_factory.mktemp("rope-collect")
    collect(small_rope_card, out, episodes=2, seed=4)
    return out


@pytest.fixture(scope="module")
def rope_recorded(tmp_path_factory, small_rope_card):
    out = tmp_path_factory.mktemp("rope-record")
    host = CellHost(small_rope_card, 4)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        summary = record(client, small_rope_card, make_policy("random-waypoints"), out, episodes=2, seed=4,
                         with_truth=True, workcell="rope")
    host.close()
    return out, summary


def _frames(path):
    with open_episode(path) as ep:
        return ep.header, ep.summary, list(ep.frames())


def test_a_websocket_recording_of_our_server_is_the_episode_collect_records(rope_recorded, rope_collected):
    out, summary = rope_recorded
    assert summary.transport == "ws" and summary.recorded == 2 and summary.interrupted == 0
    for i in range(2):
        h, s, rec = _frames(out / f"episodes/episode_{i:06d}.mcap")
        _, s_col, col = _frames(rope_collected / f"episodes/episode_{i:06d}.mcap")
        assert h.kind == "rope" and h.seed == 4 and s.status == "ok" and len(rec) == len(col) == s_col.frames
        t = np.array([f.t_ns for f in rec])
        assert (np.diff(t) > 0).all()
        for a, b in zip(rec, col):
            assert a.command.mode == b.command.mode and a.command.waypoint_index == b.command.waypoint_index
            assert np.allclose([a.command.x_m, a.command.y_m, a.command.z_m, a.command.theta_rad, a.command.opening],
                               [b.command.x_m, b.command.y_m, b.command.z_m, b.command.theta_rad, b.command.opening],
                               atol=1e-9)
            assert np.abs(a.sim["rope/nodes_m"] - b.sim["rope/nodes_m"]).max() < 1e-9
            assert int(a.sim["rope/grasped_node"]) == int(b.sim["rope/grasped_node"])
            # the reported state is the platform's: normalised to 1e-9, rotation in whole degrees
            turn = (a.gripper.theta_rad - b.gripper.theta_rad + np.pi / 2) % np.pi - np.pi / 2
            assert abs(a.gripper.x_m - b.gripper.x_m) < 1e-6 and abs(turn) < 0.01
            assert set(a.sim) == set(b.sim)


def test_recordings_label_unchanged(rope_recorded, label_raw, tmp_path):
    from gripflow.labelers.run import label_directory

    out, summary = rope_recorded
    result = label_directory(out, label_raw / "calib.json", tmp_path / "ds", workers=1)
    assert result.frames == summary.frames and result.flagged < 0.5 * result.frames and not result.failed


def test_a_calibration_grid_recorded_without_truth_calibrates(tmp_path, small_calibration_card):
    from gripflow.labelers.calibration.calibrate import calibrate_directory

    host = CellHost(small_calibration_card, 0)
    with ServerThread(host, KEY, websocket=False) as url, RobotClient(url, "robot1", KEY) as client:
        assert client.transport == "rest"  # no WebSocket offered: REST
        summary = record(client, small_calibration_card, make_policy("calibration-grid"), tmp_path / "cal",
                         episodes=1, workcell="real")
    host.close()
    assert summary.frames == 24 and summary.transport == "rest"
    header, _, frames = _frames(tmp_path / "cal/episodes/episode_000000.mcap")
    assert header.workcell == "real" and all(not f.sim for f in frames)  # no /sim/ topics without --with-truth
    cal = calibrate_directory(tmp_path / "cal")
    assert len(cal.points[0]) == 24


def test_replay_sends_an_episodes_poses_and_resume_keeps_finished_episodes(tmp_path, rope_collected,
                                                                           small_rope_card):
    src = rope_collected / "episodes/episode_000001.mcap"
    _, _, original = _frames(src)
    host = CellHost(small_rope_card, 4)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        policy = make_policy(f"replay:{src}")
        first = record(client, small_rope_card, policy, tmp_path / "r", episodes=1, seed=4, workcell="rope")
        again = record(client, small_rope_card, policy, tmp_path / "r", episodes=2, seed=4, workcell="rope")
        with pytest.raises(CollectError, match="seed 4"):
            record(client, small_rope_card, policy, tmp_path / "r", episodes=2, seed=5, workcell="rope")
    host.close()
    assert (first.recorded, again.recorded, again.skipped) == (1, 1, 1)
    _, _, replayed = _frames(tmp_path / "r/episodes/episode_000000.mcap")
    assert len(replayed) == len(original)
    assert all(a.command == b.command for a, b in zip(replayed, original))
    assert [e.status for e in load_manifest(tmp_path / "r").episodes] == ["ok", "ok"]


def test_a_bad_key_is_refused_before_anything_is_written(tmp_path, small_rope_card):
    host = CellHost(small_rope_card, 0)
    with ServerThread(host, KEY) as url:
        with pytest.raises(ApiAuthError, match="refused the API key"):
            RobotClient(url, "robot1", "not-the-key")
        with pytest.raises(ApiAuthError, match="refused the API key"):
            RobotClient(url, "robot1", "not-the-key", transport="rest").state()
    host.close()
    assert not (tmp_path / "out").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Dropping(CellHost):
    """A cell whose server goes away after ``stop_after`` base images (a lost connection)."""

    stop_after = 10
    thread = None

    def image(self, camera):
        self.count = getattr(self, "count", 0) + 1
        if self.count == self.stop_after:
            threading.Thread(target=self.thread.stop).start()
        return super().image(camera)


def test_a_lost_connection_interrupts_the_episode_keeps_its_frames_and_resume_records_it_again(
        tmp_path, small_rope_card, rope_collected):
    port = _free_port()
    host = _Dropping(small_rope_card, 4)
    server = ServerThread(host, KEY, port=port)
    host.thread = server
    url = server.start()
    client = RobotClient(url, "robot1", KEY, retries=2, backoff_s=0.05, timeout_s=5)
    with pytest.raises(CollectError, match="episode 0 was interrupted.*run the same command again to resume"):
        record(client, small_rope_card, make_policy("random-waypoints"), tmp_path / "r", episodes=1, seed=4,
               with_truth=True, workcell="rope")
    client.close()
    server.stop()
    host.close()
    _, summary, frames = _frames(tmp_path / "r/episodes/episode_000000.mcap")
    assert summary.status == "interrupted" and "failed after" in summary.reason
    assert 5 <= len(frames) == summary.frames < 30
    assert load_manifest(tmp_path / "r").episodes[0].status == "interrupted"

    host = CellHost(small_rope_card, 4)
    with ServerThread(host, KEY, port=port) as url2, RobotClient(url2, "robot1", KEY) as client:
        resumed = record(client, small_rope_card, make_policy("random-waypoints"), tmp_path / "r", episodes=1,
                         seed=4, with_truth=True, workcell="rope")
    host.close()
    assert resumed.recorded == 1
    _, summary, frames = _frames(tmp_path / "r/episodes/episode_000000.mcap")
    _, _, col = _frames(rope_collected / "episodes/episode_000000.mcap")
    assert summary.status == "ok" and len(frames) == len(col)


def _record_until_the_camera_fails(tmp_path, card, good_images: int, error: Exception, match: str):
    """Record the calibration grid from a server whose base camera raises ``error`` after ``good_images``."""
    class Failing(CellHost):
        def image(self, camera):
            self.count = getattr(self, "count", 0) + 1
            if self.count > good_images:
                raise error
            return super().image(camera)

    host = Failing(card, 0)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY, retries=1, backoff_s=0.01) as client:
        with pytest.raises(CollectError, match=match):
            record(client, card, make_policy("calibration-grid"), tmp_path / "c", episodes=1)
    host.close()
    return _frames(tmp_path / "c/episodes/episode_000000.mcap")[1:]


def test_a_server_error_interrupts_the_episode_with_the_servers_reason(tmp_path, small_calibration_card):
    summary, frames = _record_until_the_camera_fails(tmp_path, small_calibration_card, 5,
                                                     RuntimeError("camera unplugged"), "interrupted")
    assert summary.status == "interrupted" and "camera unplugged" in summary.reason and len(frames) == 5


def test_policies_refuse_what_they_cannot_drive(small_rope_card, small_calibration_card):
    with pytest.raises(CollectError, match="--calibration FILE .* or --with-truth"):
        make_policy("random-waypoints").check(small_rope_card, with_truth=False)
    with pytest.raises(CollectError, match="drives rope cards"):
        make_policy("random-waypoints").check(small_calibration_card, with_truth=True)
    with pytest.raises(CollectError, match="drives calibration cards"):
        make_policy("calibration-grid").check(small_rope_card, with_truth=False)
    with pytest.raises(CollectError, match="unknown --policy 'dance'.*calibration-grid"):
        make_policy("dance")
    with pytest.raises(CollectError, match="needs a file"):
        make_policy("replay:")


def test_push_mpc_records_the_evaluation_run(tmp_path, label_raw):
    card = load_card("push-cube", overrides={"fps": 2})  # a frame per 0.5 s while it waits: 240 at most
    host = CellHost(card, 40)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        policy = make_policy("push-mpc", calibration=str(label_raw / "calib.json"))
        summary = record(client, card, policy, tmp_path / "p", episodes=1, seed=40, workcell="push")
        status = client.eval_status()
    host.close()
    _, s, frames = _frames(tmp_path / "p/episodes/episode_000000.mcap")
    assert s.status == "ok" and summary.frames == len(frames)
    modes = {f.command.mode for f in frames}
    assert {"approach", "lower", "push", "lift", "hold"} <= modes
    assert status["status"] == "completed" and status["final_score"] > 60
    assert 119e9 <= frames[-1].t_ns <= 121e9  # the run's 120 s, on the server's clock


def test_rope_shape_mpc_records_its_moves_and_refuses_a_bad_target(tmp_path, small_rope_card):
    import numpy as np

    from gripflow.models.rope.graphdlo import GraphDLO, GraphDLOConfig, save_checkpoint

    save_checkpoint(GraphDLO(GraphDLOConfig(horizon=10, hidden=32, opening=True)), tmp_path / "run")
    host = CellHost(small_rope_card, 0)
    target = host.cell.truth()["rope/nodes_m"][:, :2] + 0.01
    np.save(tmp_path / "target.npy", target)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        policy = make_policy("rope-shape-mpc", model=str(tmp_path / "run"), target=str(tmp_path / "target.npy"),
                             moves=2)
        summary = record(client, small_rope_card, policy, tmp_path / "r", episodes=1, with_truth=True,
                         workcell="rope")
    host.close()
    assert summary.frames == 2 * 5 * small_rope_card.episode.poses_per_transition
    np.save(tmp_path / "bad.npy", np.zeros((3, 2)))
    with pytest.raises(CollectError, match="3 nodes"):
        make_policy("rope-shape-mpc", model=str(tmp_path / "run"), target=str(tmp_path / "bad.npy")) \
            .check(small_rope_card, with_truth=True)
    with pytest.raises(CollectError, match="--model RUN"):
        make_policy("rope-shape-mpc")
    cem = make_policy("rope-shape-mpc", model=str(tmp_path / "run"), target=str(tmp_path / "target.npy"), search="cem")
    cem.check(small_rope_card, with_truth=True)
    assert cem.planner.search == "cem"
    with pytest.raises(CollectError, match="--search 'grid': choose one of targets, cem"):
        make_policy("rope-shape-mpc", model=str(tmp_path / "run"), target=str(tmp_path / "target.npy"), search="grid")
    with pytest.raises(CollectError, match="--calibration FILE"):
        make_policy("push-mpc")


def test_a_refused_request_fails_the_episode_with_the_servers_message(tmp_path, small_calibration_card):
    from gripflow.errors import ApiRequestError

    summary, frames = _record_until_the_camera_fails(tmp_path, small_calibration_card, 3,
                                                     ApiRequestError(409, "the evaluation is resetting"),
                                                     "failed.*resetting.*fix what it names")
    assert summary.status == "failed" and "resetting" in summary.reason and len(frames) == 3


def test_the_key_stays_out_of_debug_logs(small_calibration_card, caplog):
    import logging

    host = CellHost(small_calibration_card, 0)
    with caplog.at_level(logging.DEBUG):
        with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
            client.state()
            client.image("base")
            client.move(0.5, 0.5, 0.0, 0.0, 0.4)
            repr(client)
    host.close()
    assert caplog.records and KEY not in caplog.text


def _seeing(policy, host):
    """Spy on the policy's rope labeller: each view it read, beside the served cell's truth at that frame."""
    from gripflow.robots.sight import RopeSight

    seen = []
    real = RopeSight.see

    def see(sight, jpeg):
        view = real(sight, jpeg)
        if jpeg is not None:
            seen.append((view, np.asarray(host.cell.truth()["rope/nodes_m"], np.float64)))
        return view

    return see, seen


def test_rope_policies_see_the_rope_through_the_camera_without_truth(tmp_path, small_rope_card, label_raw,
                                                                       monkeypatch):
    from gripflow.models.rope.graphdlo import GraphDLO, GraphDLOConfig, save_checkpoint
    from gripflow.robots.sight import RopeSight

    card, calib = small_rope_card, str(label_raw / "calib.json")
    host = CellHost(card, 4)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        policy = make_policy("random-waypoints", calibration=calib)
        see, seen = _seeing(policy, host)
        monkeypatch.setattr(RopeSight, "see", see)
        summary = record(client, card, policy, tmp_path / "w", episodes=1, seed=4, workcell="real")
        seen_waypoints = list(seen)
        save_checkpoint(GraphDLO(GraphDLOConfig(horizon=10, hidden=32, opening=True)), tmp_path / "run")
        np.save(tmp_path / "target.npy", host.cell.truth()["rope/nodes_m"][:, :2] + 0.01)
        mpc = make_policy("rope-shape-mpc", model=str(tmp_path / "run"), target=str(tmp_path / "target.npy"),
                          moves=2, calibration=calib)
        shaped = record(client, card, mpc, tmp_path / "m", episodes=1, seed=4, workcell="real")
    host.close()
    assert summary.recorded == 1 and summary.unseen == 0 and shaped.unseen == 0
    header, s, frames = _frames(tmp_path / "w/episodes/episode_000000.mcap")
    assert s.status == "ok" and header.workcell == "real"
    assert all(not f.sim for f in frames)  # no truth in a recording that saw through the camera
    assert frames[0].command.mode == "look"  # the first plan waits for the first frame
    # the labeller followed the rope through every frame, and read it where the truth is
    assert len(seen_waypoints) == len(frames)
    # ... and what it planned from is what `gripflow label` reads in the recording afterwards
    from gripflow.datasets.rope.schema import NODES_PX, OK
    from gripflow.labelers.calibration.lookup import load_calibration
    from gripflow.labelers.rope.episode import label_episode

    offline = label_episode(tmp_path / "w/episodes/episode_000000.mcap", load_calibration(calib)).arrays
    assert [v.ok for v, _ in seen_waypoints] == offline[OK][:, 0].tolist()
    np.testing.assert_allclose(np.array([v.nodes_px for v, _ in seen_waypoints]).reshape(len(frames), -1),
                               offline[NODES_PX], atol=1e-3)
    ok = [(v, t) for v, t in seen if v.ok]
    assert len(ok) >= 0.9 * len(seen)
    err_mm = [np.linalg.norm(v.nodes_m[:, :2] - t[:, :2], axis=1).mean() * 1e3 for v, t in ok]
    assert np.median(err_mm) < 0.5 and max(err_mm) < 2.0  # 0.2 mm here
    _, s, frames = _frames(tmp_path / "m/episodes/episode_000000.mcap")
    looks = sum(f.command.mode == "look" for f in frames)
    assert s.status == "ok" and looks >= 1 and len(frames) == looks + 2 * 5 * card.episode.poses_per_transition
    assert len(seen) == len(seen_waypoints) + len(frames)


class _Covered(CellHost):
    """A cell whose base camera sees only a sheet the colour of the plate for its first ``covered`` images."""

    covered = 10 ** 9

    def image(self, camera):
        import cv2

        jpeg, t = super().image(camera)
        self.count = getattr(self, "count", 0) + 1
        if self.count > self.covered:
            return jpeg, t
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        img[:] = np.median(img.reshape(-1, 3), axis=0).astype(np.uint8)
        return cv2.imencode(".jpg", img)[1].tobytes(), t


def test_a_policy_holds_still_until_the_camera_reads_the_rope(tmp_path, small_rope_card, label_raw):
    host = _Covered(small_rope_card, 4)
    host.covered = 3
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        policy = make_policy("random-waypoints", calibration=str(label_raw / "calib.json"))
        summary = record(client, small_rope_card, policy, tmp_path / "h", episodes=1, seed=4, workcell="real")
    host.close()
    _, s, frames = _frames(tmp_path / "h/episodes/episode_000000.mcap")
    modes = [f.command.mode for f in frames]
    # no image yet, then three covered ones: four still frames, then the episode as planned
    assert summary.unseen == 0 and s.status == "ok" and modes[:5] == ["look"] * 4 + ["rotate"]
    assert "look" not in modes[5:] and len(frames) > 20


def test_a_rope_the_camera_cannot_read_ends_the_episode_unseen_and_the_run_goes_on(tmp_path, small_rope_card,
                                                                                   label_raw):
    from gripflow.robots.sight import LOOK_FRAMES

    host = _Covered(small_rope_card, 4)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        policy = make_policy("random-waypoints", calibration=str(label_raw / "calib.json"))
        summary = record(client, small_rope_card, policy, tmp_path / "u", episodes=2, seed=4, workcell="real")
    host.close()
    assert summary.recorded == 2 and summary.unseen == 2 and summary.interrupted == 0
    for k in range(2):
        _, s, frames = _frames(tmp_path / f"u/episodes/episode_{k:06d}.mcap")
        assert s.status == "unseen" and "could not read the rope" in s.reason
        assert len(frames) == LOOK_FRAMES and {f.command.mode for f in frames} == {"look"}
    entries = load_manifest(tmp_path / "u").episodes
    assert [e.status for e in entries] == ["unseen", "unseen"]
    # a re-run keeps them: the camera's verdict is the episode's, not a lost connection
    host = _Covered(small_rope_card, 4)
    with ServerThread(host, KEY) as url, RobotClient(url, "robot1", KEY) as client:
        again = record(client, small_rope_card, policy, tmp_path / "u", episodes=2, seed=4, workcell="real")
    host.close()
    assert again.recorded == 0 and again.skipped == 2


def test_push_mpc_runs_as_long_as_the_evaluation_says():
    from gripflow.robots.policies import _duration_s

    assert _duration_s({"status": "Evaluation initialized", "max_duration_seconds": 180}, 120.0) == 180.0
    for said in ({}, {"max_duration_seconds": "soon"}, {"max_duration_seconds": -5}, None, {"max_duration_seconds": None},
                 {"max_duration_seconds": True}, {"max_duration_seconds": float("nan")}, {"max_duration_seconds": 1e9}):
        assert _duration_s(said, 120.0) == 120.0



@pytest.mark.parametrize("websocket", [True, False])
def test_the_platforms_camera_hiccups_are_retried_and_a_dead_camera_interrupts(tmp_path, small_calibration_card,
                                                                               websocket):
    from gripflow.errors import ApiRequestError

    class Hiccup(CellHost):  # the base camera fails as the platform's does, every `period`-th image, `length` times
        period, length = 4, 2

        def image(self, camera):
            self.count = getattr(self, "count", 0) + 1
            if camera == "base" and self.count % self.period < self.length:
                raise ApiRequestError(404, "Cannot read frame from webcam.")
            return super().image(camera)

    card = small_calibration_card
    host = Hiccup(card, 0)
    with ServerThread(host, KEY, websocket=websocket) as url, \
            RobotClient(url, "robot1", KEY, retries=3, backoff_s=0.001) as client:
        summary = record(client, card, make_policy("calibration-grid"), tmp_path / "h", episodes=1)
    host.close()
    _, s, frames = _frames(tmp_path / "h/episodes/episode_000000.mcap")
    assert s.status == "ok" and summary.interrupted == 0 and len(frames) == 6 * 4  # every grid point, despite them
    host = Hiccup(card, 0)
    host.period, host.length = 10 ** 6, 10 ** 6  # a camera that stays dead
    with ServerThread(host, KEY, websocket=websocket) as url, \
            RobotClient(url, "robot1", KEY, retries=2, backoff_s=0.001) as client:
        with pytest.raises(CollectError, match="was interrupted .*Cannot read frame from webcam"):
            record(client, card, make_policy("calibration-grid"), tmp_path / "d", episodes=1)
    host.close()
    _, s, _ = _frames(tmp_path / "d/episodes/episode_000000.mcap")
    assert s.status == "interrupted" and "failed after 3 attempts" in s.reason
