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
import threading
import time
from collections.abc import Callable

from fastapi import APIRouter, Depends, FastAPI, Request, WebSocket, WebSocketDisconnect
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from gripflow.collectors.api.host import CellHost
from gripflow.datasets.card import card_to_dict
from gripflow.datasets.cloudgripper import (API_PREFIX, EVAL_PREFIX, SIDE_PREFIX, STEP_M, as_float,
                                            encode_image_payload, pack_binary)
from gripflow.errors import ApiFormatError
from gripflow.errors import ApiRequestError as RequestError

__all__ = ["ServerThread", "create_app", "run_server"]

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

    # the platform's replies: what was done (its own keys, trailing spaces included) and the time
    def stepper(word: str, dx: int, dy: int):
        def step():  # no parameters: nothing in the query can reach the cell
            return run(lambda: (host.step_xy(dx * STEP_M, dy * STEP_M), {"move": word, "time": host.now()})[1])
        return step

    for route, (word, dx, dy) in {"moveUp": ("forward", 0, 1), "moveDown": ("backward", 0, -1), "moveLeft": ("left", -1, 0),
                                  "moveRight": ("right", 1, 0)}.items():
        robot.add_api_route(f"/{route}", stepper(word, dx, dy), methods=["GET"])

    @robot.get("/gcode/{x}/{y}")
    def gcode(x: str, y: str):
        xn, yn = _number(x, "x", 0.0, 1.0), _number(y, "y", 0.0, 1.0)
        return run(lambda: (host.move_to(x=xn, y=yn), {"gcode": f"G00 X{x} Y{y}", "time": host.now()})[1])

    @robot.get("/grip/{value}")
    def grip(value: str):
        v = _number(value, "grip", 0.0, 1.0)
        return run(lambda: (host.move_to(grip=v), {"Pinch to ": value, "time": host.now()})[1])

    @robot.get("/rotate/{angle}")
    def rotate(angle: str):
        a = _number(angle, "rotate", -360.0, 360.0)
        return run(lambda: (host.move_to(rotation_deg=a), {"Rotate to ": angle, "time": host.now()})[1])

    @robot.get("/up_down/{z}")
    def up_down(z: str):
        v = _number(z, "up_down", 0.0, 1.0)
        return run(lambda: (host.move_to(z=v), {"Up/Down to ": z, "time": host.now()})[1])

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
        def both():  # the platform's shape; like the platform, 404 without a top camera
            if "top" not in host.cell.cameras():
                raise RequestError(404, f"Cannot read frame from top camera. (card {host.card.name!r} has none; add "
                                        "a [top_camera] table to it, or ask getState and getImageBase)")
            top, base = encode_image_payload(*host.image("top")), encode_image_payload(*host.image("base"))
            return {"data_top_camera": top["data"], "time_top_camera": top["time"], "data_base_camera": base["data"],
                    "time_base_camera": base["time"], "state": host.state(), "time_state": host.now()}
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
