"""``gripflow serve``: a simulated workcell behind the CloudGripper platform's own API.

The routes, JSON shapes, units and error responses are the platform's
(:mod:`gripflow.datasets.cloudgripper`); a client written for a real CloudGripper
drives this server unchanged, and ``gripflow record`` drives both. The routes answer
at ``/api/v1.1/robot/...`` as the robot's own server does, and at
``/<robot>/api/v1.1/robot/...`` as the platform's gateway does.

Every request needs the ``apiKey`` header; a missing or wrong key gets 401. The key is
compared in constant time and never logged. gripflow's own side routes (the served
card, the simulator's truth) sit under ``/gripflow/v1/``, apart from the platform's.

Clock: *as fast as possible* (the default), a move takes the simulated gantry's
time and the cell's clock jumps by it at once; base-camera frames are at least one
frame period apart, so a client that only watches still sees time pass.
*Realtime*: the clock follows the wall clock from the episode's reset, answers wait
until the simulated motion would have finished, and time passes while nobody asks.
Timestamps are seconds since the epoch: the reset's wall time plus the cell's clock.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from fastapi import APIRouter, Depends, FastAPI, Request, WebSocket, WebSocketDisconnect
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from gripflow.collectors.api.cells import LiveCell, LivePush, make_live_cell
from gripflow.collectors.imaging import encode
from gripflow.collectors.push.target import OBSERVE_S
from gripflow.datasets.card import card_to_dict
from gripflow.datasets.cloudgripper import (API_PREFIX, EVAL_PREFIX, SIDE_PREFIX, STEP_M, Normaliser, as_float,
                                            encode_image_payload, pack_binary, polygon_json)
from gripflow.datasets.frames import GripperState
from gripflow.datasets.push.score import HORIZON_S, iou_integral, pose_footprint_px
from gripflow.errors import ApiFormatError
from gripflow.errors import ApiRequestError as RequestError

__all__ = ["CellHost", "ServerThread", "create_app", "run_server"]

_EVAL_OBJECTS = {"push-cube": "square", "push-cylinder": "circle", "push-t": "t"}


@dataclass
class _Evaluation:
    t0_s: float
    target: np.ndarray
    times: list = field(default_factory=list)
    ious: list = field(default_factory=list)
    wall_start: float = 0.0


class CellHost:
    """The served cell, its episode counter, clock and evaluation, behind one lock.

    Parameters
    ----------
    card : Card
    seed : int
        Episode ``i`` (the ``i``-th ``env/reset``, or ``env/reset?episode=i``) is
        ``(card, seed, i)``, as ``gripflow collect --seed`` would record it.
    robot : str
        The name the gateway-style routes answer to (``robot1``).
    realtime : bool
    """

    def __init__(self, card, seed: int = 0, *, robot: str = "robot1", realtime: bool = False,
                 make_cell: Callable[..., LiveCell] = make_live_cell):
        self.card, self.seed, self.robot, self.realtime = card, int(seed), robot, bool(realtime)
        self.norm = Normaliser.from_card(card)
        self.quality = card.camera.jpeg_quality
        self.lock = threading.Lock()
        self._make = make_cell
        self.cell: LiveCell | None = None
        self.index = -1
        self.evaluation: _Evaluation | None = None
        self.reset(0)

    # -- episodes and the clock -------------------------------------------------------------------
    def reset(self, index: int | None = None) -> int:
        """Start episode ``index`` (default: the next); returns its index."""
        index = self.index + 1 if index is None else int(index)
        if not 0 <= index < 1_000_000:
            raise RequestError(400, f"episode: expected a whole number from 0 to 999999, got {index}")
        new = self._make(self.card, self.seed, index)  # built first: a cell that fails to build leaves the old one
        old, self.cell = self.cell, new
        if old is not None:
            old.close()
        self.index = index
        self.epoch = time.time()
        self.evaluation = None
        self._last_base_s = -math.inf
        return index

    def now(self) -> float:
        """The current timestamp: the reset's wall time plus the cell's clock (s since the epoch)."""
        return self.epoch + self.cell.t_s

    def catch_up(self) -> None:
        """Realtime: let the cell's clock run to the wall clock (the fingers still)."""
        if self.realtime:
            behind = time.time() - self.epoch - self.cell.t_s
            if behind > 0:
                self.cell.wait(min(behind, 3600.0))

    def lag_s(self) -> float:
        """Realtime: how long the answer must wait for the simulated motion to end (s)."""
        return max(0.0, self.epoch + self.cell.t_s - time.time()) if self.realtime else 0.0

    # -- what the routes do (call holding the lock) --------------------------------------------------
    def state(self) -> dict:
        return self.norm.state_json(self.cell.gripper)

    def move_to(self, *, x: float | None = None, y: float | None = None, z: float | None = None,
                rotation_deg: float | None = None, grip: float | None = None) -> None:
        g = self.cell.gripper
        xm, ym = g.x_m, g.y_m
        if x is not None or y is not None:
            xn, yn = self.norm.to_norm(g.x_m, g.y_m)
            xm, ym = self.norm.to_m(xn if x is None else x, yn if y is None else y)
        target = GripperState(xm, ym, g.z_m if z is None else z * self.norm.lift_m,
                              g.theta_rad if rotation_deg is None else math.radians(rotation_deg) % math.pi,
                              g.opening if grip is None else grip)
        self.cell.move(target)

    def step_xy(self, dx_m: float, dy_m: float) -> None:
        g = self.cell.gripper
        self.cell.move(replace(g, x_m=g.x_m + dx_m, y_m=g.y_m + dy_m))

    def image(self, camera: str) -> tuple[bytes, float]:
        """A camera's frame as JPEG and its time. As fast as possible, a base frame is the camera's next."""
        cell = self.cell
        if camera == "top" and "top" not in cell.cameras():
            raise RequestError(404, f"card {self.card.name!r} has no top camera; add a [top_camera] table to it")
        if camera == "base" and not self.realtime:  # the camera's next frame: at least a frame after the last
            due = self._last_base_s + cell.frame_s
            if cell.t_s < due:
                cell.wait(due - cell.t_s)
            self._last_base_s = cell.t_s
        t = self.now()
        img = cell.undistorted_base() if camera == "undistorted" else cell.raw_image(camera)
        return encode(img, self.quality), t

    def truth(self) -> dict:
        arrays = self.cell.truth()
        return {"time": self.now(), "episode_index": self.index, "violation": self.cell.violation,
                "truth": {k: np.asarray(v).tolist() for k, v in arrays.items()},
                "dtypes": {k: str(np.asarray(v).dtype) for k, v in arrays.items()}}

    # -- the evaluation (push cards) --------------------------------------------------------------
    def _push(self) -> LivePush:
        if not isinstance(self.cell, LivePush):
            raise RequestError(404, f"the evaluation routes score planar pushing; this server runs card "
                               f"{self.card.name!r} ({self.card.kind}); serve a push card")
        return self.cell

    def eval_start(self) -> dict:
        cell = self._push()
        ev = _Evaluation(cell.t_s, cell.target_pose, wall_start=self.now())
        self.evaluation = ev

        def on_time(t_s: float) -> None:
            while (len(ev.times) * OBSERVE_S <= t_s - ev.t0_s + 1e-9) and len(ev.times) * OBSERVE_S < HORIZON_S:
                ev.times.append(len(ev.times) * OBSERVE_S)
                ev.ious.append(cell.iou(ev.target))

        cell.on_time = on_time
        on_time(cell.t_s)
        return {"status": "Evaluation initialized", "max_duration_seconds": HORIZON_S, "system_time_start": self.now()}

    def eval_target(self) -> dict:
        cell = self._push()
        target = self.evaluation.target if self.evaluation else cell.target_pose
        return {"task": "planar_pushing", "target_object": _EVAL_OBJECTS.get(self.card.name, self.card.name),
                "coordinate_space": "undistorted_pixel_2d",
                "geometry": polygon_json(pose_footprint_px(cell.camera, cell.cell.footprint, target))}

    def eval_status(self) -> dict:
        cell = self._push()
        ev = self.evaluation
        if ev is None:
            raise RequestError(409, "no evaluation is running; start one with /api/v1.1/eval/start")
        elapsed = cell.t_s - ev.t0_s
        if elapsed < HORIZON_S:
            return {"status": "running", "time_elapsed": elapsed, "time_remaining": HORIZON_S - elapsed,
                    "current_iou": cell.iou(ev.target)}
        t, iou = np.asarray(ev.times), np.asarray(ev.ious)
        return {"status": "completed", "final_score": iou_integral(t, iou, horizon_s=HORIZON_S),
                "iou_history": [{"t": float(a), "iou": float(b)} for a, b in zip(t, iou)],
                "message": f"Evaluation completed: integral of IoU over {HORIZON_S:g} s"}

    def close(self) -> None:
        if self.cell is not None:
            self.cell.close()
            self.cell = None


def _number(value, name: str, lo: float, hi: float) -> float:
    try:
        return as_float(value, name, lo, hi)
    except ApiFormatError as exc:
        raise RequestError(400, str(exc)) from None


def create_app(host: CellHost, token: str, *, websocket: bool = True):
    """The FastAPI application serving ``host`` to clients that send ``apiKey: token``; ``websocket=False``
    leaves the WebSocket out (REST only, as behind a proxy that does not pass it)."""
    if not token:
        raise ValueError("the server needs a non-empty API key")
    key = token.encode()

    def authorised(value: str | None) -> bool:
        return value is not None and hmac.compare_digest(value.encode(), key)

    def check(request: Request) -> None:
        if not authorised(request.headers.get("apikey")):  # first: without the key, nothing is told
            raise RequestError(401, "missing or wrong apiKey header")
        robot = request.path_params.get("robot")
        if robot is not None and robot != host.robot:
            raise RequestError(404, f"no robot {robot!r} here; this server is {host.robot!r}")

    app = FastAPI(title=f"gripflow: {host.card.name} as a CloudGripper", docs_url=None, redoc_url=None,
                  openapi_url=None)

    @app.exception_handler(RequestError)
    async def _request_error(request, exc: RequestError):
        return JSONResponse({"error": str(exc)}, status_code=exc.status)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request, exc):
        return JSONResponse({"error": str(exc.detail)}, status_code=exc.status_code)

    @app.exception_handler(RequestValidationError)
    async def _bad_request(request, exc):
        return JSONResponse({"error": f"bad request: {exc.errors()}"}, status_code=400)

    def run(fn):
        with host.lock:
            try:
                host.catch_up()
                out = fn()
            except RequestError:
                raise
            except Exception as exc:  # answered as the platform answers, and the server goes on
                raise RequestError(500, f"server error: {type(exc).__name__}: {exc}") from None
            lag = host.lag_s()
        if lag:
            time.sleep(lag)
        return out

    robot = APIRouter(dependencies=[Depends(check)])
    ev = APIRouter(dependencies=[Depends(check)])

    @robot.get("/getState")
    def get_state():
        return run(lambda: {"state": host.state(), "timestamp": host.now()})

    def stepper(dx: int, dy: int):
        def step():  # no parameters: nothing in the query can reach the cell
            return run(lambda: (host.step_xy(dx * STEP_M, dy * STEP_M), {"time": host.now()})[1])
        return step

    for route, (dx, dy) in {"moveUp": (0, 1), "moveDown": (0, -1), "moveLeft": (-1, 0), "moveRight": (1, 0)}.items():
        robot.add_api_route(f"/{route}", stepper(dx, dy), methods=["GET"])

    @robot.get("/gcode/{x}/{y}")
    def gcode(x: str, y: str):
        xn, yn = _number(x, "x", 0.0, 1.0), _number(y, "y", 0.0, 1.0)
        return run(lambda: (host.move_to(x=xn, y=yn), {"time": host.now()})[1])

    @robot.get("/grip/{value}")
    def grip(value: str):
        v = _number(value, "grip", 0.0, 1.0)
        return run(lambda: (host.move_to(grip=v), {"time": host.now()})[1])

    @robot.get("/rotate/{angle}")
    def rotate(angle: str):
        a = _number(angle, "rotate", -360.0, 360.0)
        return run(lambda: (host.move_to(rotation_deg=a), {"time": host.now()})[1])

    @robot.get("/up_down/{z}")
    def up_down(z: str):
        v = _number(z, "up_down", 0.0, 1.0)
        return run(lambda: (host.move_to(z=v), {"time": host.now()})[1])

    @robot.get("/calibrate")
    def calibrate():
        return run(lambda: {"status": "Calibrate", "time": host.now()})

    def imager(camera: str):
        def image():
            return run(lambda: encode_image_payload(*host.image(camera)))
        return image

    for route, camera in {"getImageBase": "base", "getImageBaseUndistorted": "undistorted",
                          "getImageTop": "top"}.items():
        robot.add_api_route(f"/{route}", imager(camera), methods=["GET"])

    @robot.get("/getAllStates")
    def get_all_states():
        def both():
            out = {"state": host.state(), "timestamp": host.now(), "base": encode_image_payload(*host.image("base"))}
            if "top" in host.cell.cameras():
                out["top"] = encode_image_payload(*host.image("top"))
            return out
        return run(both)

    @robot.get("/env/reset")
    def env_reset(episode: str | None = None):
        index = None if episode is None else int(_number(episode, "episode", 0, 999_999))
        return run(lambda: {"status": "success", "message": "Environment reset successfully.",
                            "episode_index": host.reset(index)})

    @ev.get("/start")
    def eval_start():
        return run(host.eval_start)

    @ev.get("/target")
    def eval_target():
        return run(host.eval_target)

    @ev.get("/status")
    def eval_status():
        return run(host.eval_status)

    side = APIRouter(dependencies=[Depends(check)])

    @side.get("/card")
    def side_card():
        return run(lambda: {"card_name": host.card.name, "kind": host.card.kind, "card": card_to_dict(host.card),
                            "seed": host.seed, "episode_index": host.index, "robot": host.robot,
                            "realtime": host.realtime})

    @side.get("/truth")
    def side_truth():
        return run(host.truth)

    for prefix in ("", "/{robot}"):
        app.include_router(robot, prefix=prefix + API_PREFIX)
        app.include_router(ev, prefix=prefix + EVAL_PREFIX)
    app.include_router(side, prefix=SIDE_PREFIX)

    ws_on = websocket

    async def websocket_route(ws: WebSocket):
        name = ws.path_params.get("robot")
        if not authorised(ws.headers.get("apikey")):
            await ws.send_denial_response(JSONResponse({"error": "missing or wrong apiKey header"}, status_code=401))
            return
        if name is not None and name != host.robot:
            await ws.send_denial_response(JSONResponse({"error": f"no robot {name!r} here; this server is "
                                                                 f"{host.robot!r}"}, status_code=404))
            return
        await ws.accept()
        try:
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    return
                raw = message.get("text")
                if raw is None:  # the platform's requests are JSON text; a binary one is answered, not fatal
                    await ws.send_text(json.dumps({"error": "Invalid JSON: send requests as text frames"}))
                    continue
                # the simulation runs in a worker thread, under the cell's lock, never on the event loop
                reply, lag = await run_in_threadpool(_ws_answer, host, raw)
                if lag:
                    await asyncio.sleep(lag)
                if isinstance(reply, bytes):
                    await ws.send_bytes(reply)
                else:
                    await ws.send_text(json.dumps(reply))
        except WebSocketDisconnect:
            return

    if ws_on:
        app.add_api_websocket_route(API_PREFIX + "/ws", websocket_route)
        app.add_api_websocket_route("/{robot}" + API_PREFIX + "/ws", websocket_route)
    return app


def _ws_answer(host: CellHost, raw: str):
    """(answer, lag_s) to one WebSocket request: a JSON object or a binary frame for images, and how long the
    answer waits in realtime (taken under the lock)."""
    try:
        msg = json.loads(raw)
    except (ValueError, RecursionError):
        return {"error": "Invalid JSON"}, 0.0
    if not isinstance(msg, dict) or msg.get("action") is None:
        return {"error": 'Missing "action" field'}, 0.0
    action = msg["action"]
    if not isinstance(action, str):
        return {"error": f"Unknown action: {action!r}"}, 0.0
    with host.lock:
        try:
            host.catch_up()
            out = _ws_action(host, action, msg)
        except RequestError as exc:
            out = {"action": action, "error": str(exc)}
        except Exception as exc:  # the socket stays open: one bad request is answered, not fatal
            out = {"action": action, "error": f"server error: {type(exc).__name__}: {exc}"}
        return out, host.lag_s()


def _ws_action(host: CellHost, action, msg: dict):
    if action in ("getImageBase", "getImageTop"):
        jpeg, t = host.image("base" if action == "getImageBase" else "top")
        return pack_binary({"action": action, "time": t}, jpeg)
    if action == "getAllStates":
        if "top" not in host.cell.cameras():
            return {"action": action, "error": "Cannot read frame from top camera."}
        top, t_top = host.image("top")
        base, t_base = host.image("base")
        return pack_binary({"action": action, "state": host.state(), "time_state": host.now(), "time_top_camera": t_top,
                            "time_base_camera": t_base, "top_image_size": len(top)}, top, base)
    if action == "getState":
        return {"action": action, "state": host.state(), "timestamp": host.now()}
    steps = {"moveUp": (0, 1, "forward"), "moveDown": (0, -1, "backward"), "moveLeft": (-1, 0, "left"),
             "moveRight": (1, 0, "right")}
    if action in steps:
        dx, dy, word = steps[action]
        host.step_xy(dx * STEP_M, dy * STEP_M)
        return {"action": action, "move": word, "time": host.now()}
    if action == "gcode":
        if msg.get("x") is None or msg.get("y") is None:
            return {"action": action, "error": 'Missing "x" or "y"'}
        x, y = _number(msg["x"], "x", 0.0, 1.0), _number(msg["y"], "y", 0.0, 1.0)
        host.move_to(x=x, y=y)
        return {"action": action, "gcode": f"G00 X{x} Y{y}", "time": host.now()}
    singles = {"grip": ("grip_angle", 0.0, 1.0), "rotate": ("rotate_angle", -360.0, 360.0),
               "upDown": ("z_angle", 0.0, 1.0)}
    if action in singles:
        key, lo, hi = singles[action]
        if msg.get(key) is None:
            return {"action": action, "error": f'Missing "{key}"'}
        v = _number(msg[key], key, lo, hi)
        host.move_to(**{"grip": {"grip": v}, "rotate": {"rotation_deg": v}, "upDown": {"z": v}}[action])
        return {"action": action, key: msg[key], "time": host.now()}
    if action == "step":
        vec = msg.get("action_vector")
        if not isinstance(vec, list) or len(vec) != 5:
            return {"action": action, "error": "Missing action_vector: [x, y, z, rotation, grip]"}
        names = (("x", 0.0, 1.0), ("y", 0.0, 1.0), ("z", 0.0, 1.0), ("rotation", -360.0, 360.0), ("grip", 0.0, 1.0))
        x, y, z, rot, grip = (_number(v, f"action_vector.{n}", lo, hi) for v, (n, lo, hi) in zip(vec, names))
        host.move_to(x=x, y=y, z=z, rotation_deg=rot, grip=grip)
        return {"action": action, "action_vector": [x, y, z, int(rot), grip], "time": host.now()}
    if action == "calibrate":
        return {"action": action, "status": "Calibrate", "time": host.now()}
    return {"error": f"Unknown action: {action}"}


def _config(app, bind: str, port: int):
    import uvicorn

    # no access log: it would print every request; the key travels in a header it never shows, but keep it quiet
    return uvicorn.Config(app, host=bind, port=port, log_level="warning", access_log=False, ws="websockets-sansio",
                          lifespan="off")


def run_server(host: CellHost, token: str, *, bind: str = "127.0.0.1", port: int = 8000,
               on_ready: Callable[[str], None] | None = None) -> None:
    """Serve ``host`` until Ctrl-C (uvicorn in this thread)."""
    import uvicorn

    server = uvicorn.Server(_config(create_app(host, token), bind, port))
    if on_ready is not None:
        _announce(server, on_ready)
    server.run()


def _url(address: str, port: int) -> str:
    return f"http://[{address}]:{port}" if ":" in address else f"http://{address}:{port}"


def _announce(server, on_ready) -> None:
    def wait():
        while not server.started:
            if getattr(server, "should_exit", False):
                return
            time.sleep(0.02)
        sock = server.servers[0].sockets[0].getsockname()
        on_ready(_url(sock[0], sock[1]))

    threading.Thread(target=wait, daemon=True).start()


class ServerThread:
    """A server in a background thread, for tests and benchmarks: ``with ServerThread(host, key) as url: ...``.

    ``port=0`` picks a free port; :attr:`url` is where it listens. :meth:`stop` ends it (the
    connections drop, as a real server's do when it goes away).
    """

    def __init__(self, host: CellHost, token: str, *, bind: str = "127.0.0.1", port: int = 0, websocket: bool = True):
        import uvicorn

        self.host = host
        self.server = uvicorn.Server(_config(create_app(host, token, websocket=websocket), bind, port))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.url = ""

    def start(self) -> str:
        self.thread.start()
        t0 = time.time()
        while not self.server.started:
            if not self.thread.is_alive() or time.time() - t0 > 20:
                raise RuntimeError("the API server did not start")
            time.sleep(0.01)
        sock = self.server.servers[0].sockets[0].getsockname()
        self.url = _url(sock[0], sock[1])
        return self.url

    def stop(self) -> None:
        self.server.should_exit = True
        self.server.force_exit = True
        self.thread.join(timeout=10)

    def __enter__(self) -> str:
        return self.start()

    def __exit__(self, *exc):
        self.stop()
