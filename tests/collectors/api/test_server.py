"""``gripflow serve``'s server over real HTTP and a real WebSocket on 127.0.0.1: shapes, keys, errors, clocks."""

from __future__ import annotations

import base64
import json
import time

import cv2
import httpx
import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from gripflow.collectors.api.host import CellHost
from gripflow.collectors.api.server import ServerThread
from gripflow.datasets import load_card
from gripflow.datasets.cloudgripper import STATE_KEYS, unpack_binary
from gripflow.datasets.push.score import iou_integral
from tests.conftest import TOP_CAMERA_TOML

KEY = "test-key-7f3a"
API = "/api/v1.1/robot"


@pytest.fixture(scope="module")
def push_server():
    host = CellHost(load_card("push-cube"), 3)
    with ServerThread(host, KEY) as url:
        yield url, host
    host.close()


@pytest.fixture(scope="module")
def rope_server(small_rope_card):
    host = CellHost(small_rope_card, 1)
    with ServerThread(host, KEY) as url:
        yield url, host
    host.close()


def _client(url, key=KEY):
    return httpx.Client(base_url=url, headers={"apiKey": key}, timeout=30)


def _jpeg(payload):
    img = cv2.imdecode(np.frombuffer(base64.b64decode(payload["data"].encode("latin-1")), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (480, 640, 3)
    return img


def test_the_server_listens_on_localhost_by_default(push_server):
    url, _ = push_server
    assert url.startswith("http://127.0.0.1:")


@pytest.mark.parametrize("headers", [{}, {"apiKey": "wrong"}, {"apiKey": ""}])
def test_a_request_without_the_right_key_gets_401(push_server, headers):
    url, _ = push_server
    for path in (f"{API}/getState", f"/robot1{API}/gcode/0.5/0.5", "/api/v1.1/eval/status", "/gripflow/v1/truth"):
        r = httpx.get(url + path, headers=headers)
        assert r.status_code == 401 and r.json() == {"error": "missing or wrong apiKey header"}
    with pytest.raises(InvalidStatus) as exc:
        connect(url.replace("http", "ws") + f"{API}/ws", additional_headers=headers)
    assert exc.value.response.status_code == 401


def test_every_route_answers_in_the_platforms_shape(push_server):
    url, host = push_server
    with _client(url) as c:
        for prefix in ("", "/robot1"):
            body = c.get(f"{prefix}{API}/getState").json()
            assert set(body) == {"state", "timestamp"} and tuple(body["state"]) == STATE_KEYS
            assert abs(body["timestamp"] - time.time()) < 3600
            replies = {"moveUp": {"move": "forward"}, "moveDown": {"move": "backward"}, "moveLeft": {"move": "left"},
                       "moveRight": {"move": "right"}, "gcode/0.4/0.6": {"gcode": "G00 X0.4 Y0.6"},
                       "grip/0.5": {"Pinch to ": "0.5"}, "rotate/45": {"Rotate to ": "45"},
                       "up_down/1": {"Up/Down to ": "1"}, "calibrate": {"status": "Calibrate"}}
            for route, said in replies.items():  # the platform's own keys, and the time
                r = c.get(f"{prefix}{API}/{route}")
                body = r.json()
                assert r.status_code == 200 and isinstance(body.pop("time"), float) and body == said, route
            for route in ("getImageBase", "getImageBaseUndistorted"):
                body = c.get(f"{prefix}{API}/{route}").json()
                assert set(body) == {"data", "time"}
                _jpeg(body)
        state = c.get(f"{API}/getState").json()["state"]
        assert state["x_norm"] == pytest.approx(0.4, abs=0.02) and state["y_norm"] == pytest.approx(0.6, abs=0.02)
        assert state["rotation"] == 45 and state["claw_norm"] == 0.5 and state["z_norm"] == pytest.approx(1.0)
        c.get(f"{API}/moveRight")
        after = c.get(f"{API}/getState").json()["state"]
        assert after["x_norm"] - state["x_norm"] == pytest.approx(0.01 / 0.22, abs=1e-6)
        r = c.get(f"{API}/getAllStates")  # as on the platform: no top camera, no answer
        assert r.status_code == 404 and r.json()["error"].startswith("Cannot read frame from top camera.")
        reset = c.get(f"{API}/env/reset").json()
        assert reset["status"] == "success" and reset["episode_index"] == host.index
        assert c.get(f"{API}/env/reset?episode=7").json()["episode_index"] == 7


def test_bad_requests_get_400_naming_the_field_and_unknown_ones_404(push_server):
    url, _ = push_server
    with _client(url) as c:
        for route, field in (("gcode/abc/0.5", "x"), ("gcode/0.5/1.5", "y"), ("grip/nan", "grip"),
                             ("up_down/-1", "up_down"), ("env/reset?episode=-3", "episode")):
            r = c.get(f"{API}/{route}")
            assert r.status_code == 400 and r.json()["error"].startswith(field), (route, r.json())
        r = c.get(f"/robot9{API}/getState")
        assert r.status_code == 404 and "robot9" in r.json()["error"]
        assert c.get("/api/v1.1/robot/teleport").status_code == 404
        r = c.get(f"{API}/getImageTop")
        assert r.status_code == 404 and "top camera" in r.json()["error"]


def test_the_websocket_answers_json_and_binary_image_frames(push_server):
    url, _ = push_server
    with connect(url.replace("http", "ws") + f"/robot1{API}/ws", additional_headers={"apiKey": KEY}) as ws:
        ws.send(json.dumps({"action": "step", "action_vector": [0.3, 0.4, 1.0, 30, 1.0]}))
        step = json.loads(ws.recv())
        assert step["action"] == "step" and step["action_vector"] == [0.3, 0.4, 1.0, 30, 1.0]
        ws.send(json.dumps({"action": "getState"}))
        state = json.loads(ws.recv())
        assert state["state"]["x_norm"] == pytest.approx(0.3, abs=1e-6) and state["state"]["rotation"] == 30
        ws.send(json.dumps({"action": "getImageBase"}))
        meta, jpeg = unpack_binary(ws.recv())
        assert meta["action"] == "getImageBase" and meta["time"] >= state["timestamp"]
        assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).shape == (480, 640, 3)
        for bad, error in (("{not json", "Invalid JSON"), (json.dumps({"x": 1}), 'Missing "action" field'),
                           (json.dumps({"action": "fly"}), "Unknown action: fly"),
                           (json.dumps({"action": "gcode", "x": 0.5}), 'Missing "x" or "y"'),
                           (json.dumps({"action": "step", "action_vector": [1, 2]}), "Missing action_vector"),
                           (json.dumps({"action": "grip", "grip_angle": 7}), "grip_angle: expected")):
            ws.send(bad)
            assert error in json.loads(ws.recv())["error"]
        ws.send(json.dumps({"action": "getState"}))  # the socket survives bad requests
        assert "state" in json.loads(ws.recv())


def test_the_evaluation_scores_the_push_with_the_iou_integral(push_server):
    url, host = push_server
    with _client(url) as c:
        c.get(f"{API}/env/reset?episode=0")
        start = c.get("/api/v1.1/eval/start").json()
        assert start["status"] == "Evaluation initialized" and start["max_duration_seconds"] == 120
        target = c.get("/api/v1.1/eval/target").json()
        assert target["task"] == "planar_pushing" and target["target_object"] == "square"
        assert target["coordinate_space"] == "undistorted_pixel_2d" and target["geometry"]["type"] == "polygon"
        assert len(target["geometry"]["points"]) == 4 and set(target["geometry"]["points"][0]) == {"x", "y"}
        running = c.get("/api/v1.1/eval/status").json()
        assert running["status"] == "running" and running["time_remaining"] == pytest.approx(120)
        # as fast as possible, each base frame is the camera's next: watching 120 s of frames ends the run
        for _ in range(int(120 * host.card.fps) + 2):
            c.get(f"{API}/getImageBase")
        done = c.get("/api/v1.1/eval/status").json()
    assert done["status"] == "completed"
    hist = done["iou_history"]
    t = np.array([h["t"] for h in hist])
    iou = np.array([h["iou"] for h in hist])
    assert t[0] == 0 and np.allclose(np.diff(t), 0.5) and t[-1] < 120
    assert done["final_score"] == pytest.approx(iou_integral(t, iou))
    assert np.allclose(iou, iou[0])  # nothing pushed the object: its IoU with the target held


def test_the_evaluation_routes_refuse_a_card_that_is_not_a_push(rope_server):
    url, _ = rope_server
    with _client(url) as c:
        r = c.get("/api/v1.1/eval/start")
    assert r.status_code == 404 and "planar pushing" in r.json()["error"] and "rope-standard" in r.json()["error"]


def test_side_routes_serve_the_card_and_the_truth_apart_from_the_platforms(rope_server):
    url, host = rope_server
    with _client(url) as c:
        card = c.get("/gripflow/v1/card").json()
        assert card["card_name"] == "rope-standard" and card["seed"] == 1 and card["card"]["kind"] == "rope"
        truth = c.get("/gripflow/v1/truth").json()
        assert np.asarray(truth["truth"]["rope/nodes_m"]).shape == (host.card.rope.gt_nodes, 3)
        assert truth["dtypes"]["rope/grasped_node"] == "int64" and truth["violation"] == ""
        assert c.get(f"{API}/gripflow/v1/truth").status_code == 404


def test_a_failing_cell_gets_500_with_the_reason_and_the_server_goes_on():
    class Broken(CellHost):
        def image(self, camera):
            raise RuntimeError("camera unplugged")

    host = Broken(load_card("push-cube"), 0)
    with ServerThread(host, KEY) as url, _client(url) as c:
        r = c.get(f"{API}/getImageBase")
        assert r.status_code == 500 and "camera unplugged" in r.json()["error"]
        assert c.get(f"{API}/getState").status_code == 200
        with connect(url.replace("http", "ws") + f"{API}/ws", additional_headers={"apiKey": KEY}) as ws:
            ws.send(json.dumps({"action": "getImageBase"}))
            assert "camera unplugged" in json.loads(ws.recv())["error"]
    host.close()


def test_realtime_answers_when_the_simulated_motion_would_have_ended():
    host = CellHost(load_card("push-cube"), 0, realtime=True)
    with ServerThread(host, KEY) as url, _client(url) as c:
        c.get(f"{API}/gcode/0.3/0.5")
        t0 = time.perf_counter()
        c.get(f"{API}/gcode/0.7/0.5")  # 0.4 x 220 mm = 88 mm at the gantry's 0.1 m/s
        took = time.perf_counter() - t0
        time.sleep(0.3)
        state_t = c.get(f"{API}/getState").json()["timestamp"]
    host.close()
    assert 0.8 < took < 3.0
    assert state_t == pytest.approx(time.time(), abs=1.0)  # the clock ran on while nobody asked


def test_query_strings_never_reach_the_cell_and_the_key_is_checked_before_the_robot(push_server):
    url, _ = push_server
    with _client(url) as c:
        before = c.get(f"{API}/getState").json()["state"]["x_norm"]
        assert c.get(f"{API}/moveRight?dx=3").status_code == 200
        after = c.get(f"{API}/getState").json()["state"]["x_norm"]
        assert after - before == pytest.approx(0.01 / 0.22, abs=1e-6) or after == pytest.approx(before)  # a wall
        assert c.get(f"{API}/getImageBase?camera=top").status_code == 200  # ignored: the base camera answers
    r = httpx.get(url + f"/robot9{API}/getState")
    assert r.status_code == 401  # without the key nothing is told, not even which robots exist


def test_the_websocket_answers_binary_and_strange_requests_and_stays_open(push_server):
    url, _ = push_server
    with connect(url.replace("http", "ws") + f"{API}/ws", additional_headers={"apiKey": KEY}) as ws:
        ws.send(b"\x00\x01binary")
        assert "text frames" in json.loads(ws.recv())["error"]
        ws.send(json.dumps({"action": ["getState"]}))
        assert "Unknown action" in json.loads(ws.recv())["error"]
        ws.send("[" * 100000 + "]" * 100000)
        assert json.loads(ws.recv())["error"] == "Invalid JSON"
        ws.send(json.dumps({"action": "getState"}))
        assert "state" in json.loads(ws.recv())


TOP = 'extends = "rope-standard"\n' + TOP_CAMERA_TOML


def test_a_cell_with_a_top_camera_answers_every_image_route_and_action_in_the_platforms_shape(tmp_path):
    (tmp_path / "overhead.toml").write_text(TOP)
    host = CellHost(load_card(str(tmp_path / "overhead.toml")), 2)
    try:
        _check_every_image_route_and_action(host)
    finally:
        host.close()


def _check_every_image_route_and_action(host):
    import struct

    with ServerThread(host, KEY) as url:
        with _client(url) as c:
            top = c.get(f"{API}/getImageTop").json()
            assert set(top) == {"data", "time"}
            img = cv2.imdecode(np.frombuffer(base64.b64decode(top["data"].encode("latin-1")), np.uint8), 1)
            assert img.shape == (240, 320, 3)
            every = c.get(f"{API}/getAllStates").json()
            assert set(every) == {"data_top_camera", "time_top_camera", "data_base_camera", "time_base_camera",
                                  "state", "time_state"}
            assert tuple(every["state"]) == STATE_KEYS
            assert all(isinstance(every[k], float) for k in ("time_top_camera", "time_base_camera", "time_state"))
            _jpeg({"data": every["data_base_camera"]})
            img = cv2.imdecode(np.frombuffer(base64.b64decode(every["data_top_camera"].encode("latin-1")), np.uint8), 1)
            assert img.shape == (240, 320, 3)
        with connect(url.replace("http", "ws") + f"{API}/ws", additional_headers={"apiKey": KEY}) as ws:
            ws.send(json.dumps({"action": "getImageTop"}))
            raw = ws.recv()
            n = struct.unpack(">I", raw[:4])[0]  # a 4-byte big-endian length, the JSON, then the JPEG
            meta, jpeg = json.loads(raw[4:4 + n]), raw[4 + n:]
            assert meta["action"] == "getImageTop" and isinstance(meta["time"], float)
            assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), 1).shape == (240, 320, 3)
            ws.send(json.dumps({"action": "getAllStates"}))
            raw = ws.recv()
            n = struct.unpack(">I", raw[:4])[0]
            meta, images = json.loads(raw[4:4 + n]), raw[4 + n:]
            assert {"state", "time_state", "time_top_camera", "time_base_camera", "top_image_size"} <= set(meta)
            k = meta["top_image_size"]
            assert cv2.imdecode(np.frombuffer(images[:k], np.uint8), 1).shape == (240, 320, 3)
            assert cv2.imdecode(np.frombuffer(images[k:], np.uint8), 1).shape == (480, 640, 3)
            actions = {"moveUp": {"move": "forward"}, "moveDown": {"move": "backward"}, "moveLeft": {"move": "left"},
                       "moveRight": {"move": "right"}, "calibrate": {"status": "Calibrate"}}
            for action, said in actions.items():
                ws.send(json.dumps({"action": action}))
                body = json.loads(ws.recv())
                assert body.pop("action") == action and isinstance(body.pop("time"), float) and body == said
            for action, key, value in (("gcode", None, None), ("grip", "grip_angle", 0.3),
                                       ("rotate", "rotate_angle", 20), ("upDown", "z_angle", 0.5)):
                msg = {"action": action, "x": 0.5, "y": 0.25} if key is None else {"action": action, key: value}
                ws.send(json.dumps(msg))
                body = json.loads(ws.recv())
                assert body["action"] == action and isinstance(body["time"], float)
                assert body == {**({"gcode": "G00 X0.5 Y0.25"} if key is None else {key: value}), "action": action,
                                "time": body["time"]}
            ws.send(json.dumps({"action": "getState"}))
            state = json.loads(ws.recv())["state"]
            assert state["claw_norm"] == pytest.approx(0.3) and state["rotation"] == 20
            assert state["z_norm"] == pytest.approx(0.5) and state["x_norm"] == pytest.approx(0.5, abs=0.02)
