"""A client of the CloudGripper platform's API: the real platform's robots, or ``gripflow serve``.

:class:`RobotClient` speaks the WebSocket when the server offers it and REST otherwise,
retries a failed request with exponential backoff, and turns every failure into one
of :mod:`gripflow.errors`' ``Api*`` errors. The key travels only in the ``apiKey``
header; no message, exception or ``repr`` shows it.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from dataclasses import dataclass

from gripflow.datasets.cloudgripper import (EVAL_PREFIX, SIDE_PREFIX, decode_image_payload, is_transient_error,
                                            robot_base_url, unpack_binary)
from gripflow.errors import ApiAuthError, ApiConnectionError, ApiFormatError, ApiRequestError, ApiServerError

__all__ = ["TRANSPORTS", "RobotClient"]

TRANSPORTS = ("auto", "ws", "rest")
# the websockets library logs every handshake header (the apiKey among them) at DEBUG: its logger here never does
_QUIET = logging.getLogger("gripflow.robots.websocket")
_QUIET.setLevel(logging.WARNING)
_QUIET.propagate = False
# relative moves: sent twice, they move twice, so a dropped request is never re-sent
_NOT_IDEMPOTENT = {"moveUp", "moveDown", "moveLeft", "moveRight"}


@dataclass(frozen=True)
class _Target:
    x: float
    y: float
    z: float
    rotation: float
    grip: float


class RobotClient:
    """One robot of a server that speaks the platform's API.

    Parameters
    ----------
    url : str
        The server: ``https://cloudgripper.eecs.kth.se:8443`` or ``http://127.0.0.1:8000``.
    robot : str
        The robot's name, ``robot1`` … ``robot32``.
    token : str
        The API key (read it from the environment; never pass it on a command line).
    transport : {"auto", "ws", "rest"}
        ``auto`` uses the WebSocket when the server accepts one, REST otherwise.
    retries : int
        Further attempts after a failed request (connection errors and 5xx answers).
    backoff_s : float
        The first retry's wait; each next one waits twice as long.
    timeout_s : float
        How long one request may take.
    """

    def __init__(self, url: str, robot: str, token: str, *, transport: str = "auto", retries: int = 3,
                 backoff_s: float = 0.2, timeout_s: float = 30.0):
        import httpx

        if transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, got {transport!r}")
        if not token:
            raise ApiAuthError("no API key: set the environment variable named by --token-env")
        self.url, self.robot = url.rstrip("/"), robot
        self.base = robot_base_url(self.url, robot)
        self.eval_base = f"{self.url}/{robot}{EVAL_PREFIX}"
        self.side_base = f"{self.url}{SIDE_PREFIX}"
        self.retries, self.backoff_s, self.timeout_s = int(retries), float(backoff_s), float(timeout_s)
        self._headers = {"apiKey": token}
        self._http = httpx.Client(headers=self._headers, timeout=timeout_s)
        self._ws = self._ws_stack = None
        self._wanted = transport
        self.transport = "rest"
        self._last: _Target | None = None
        if transport != "rest":
            self._open_ws(required=transport == "ws")

    def __repr__(self) -> str:
        return f"RobotClient({self.url!r}, {self.robot!r}, transport={self.transport!r})"

    # -- transport ---------------------------------------------------------------------------------
    def _open_ws(self, *, required: bool) -> None:
        from websockets.exceptions import InvalidHandshake, InvalidStatus
        from websockets.sync.client import connect

        ws_url = "ws" + self.base[len("http"):] + "/ws" if self.base.startswith("http") else self.base + "/ws"
        try:
            stack = contextlib.ExitStack()
            self._ws = stack.enter_context(connect(ws_url, additional_headers=self._headers,
                                                   open_timeout=self.timeout_s, max_size=64 * 2 ** 20,
                                                   compression=None, logger=_QUIET))
            self._ws_stack = stack
            self.transport = "ws"
        except InvalidStatus as exc:
            status = exc.response.status_code
            if status == 401:
                raise ApiAuthError(f"{self.url}: the server refused the API key (401)") from None
            if required:
                raise ApiConnectionError(f"{self.url}: no WebSocket at {self.robot}'s /ws (HTTP {status})") from None
        except (OSError, InvalidHandshake, TimeoutError) as exc:
            if required:
                raise ApiConnectionError(f"{self.url}: cannot open the WebSocket ({type(exc).__name__}: {exc})") \
                    from None

    def close(self) -> None:
        self._drop_ws()
        self._http.close()

    def _drop_ws(self) -> None:
        stack, self._ws, self._ws_stack = self._ws_stack, None, None
        if stack is not None:
            try:
                stack.close()
            except Exception:  # a connection already gone closes with an error: nothing is lost
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _wait(self, attempt: int) -> None:
        time.sleep(self.backoff_s * 2 ** attempt)

    def _get(self, url: str, what: str) -> dict:
        """GET ``url``; retried on connection errors and 5xx; returns the JSON object."""
        import httpx

        last, server_failed = "", False
        for attempt in range(self.retries + 1):
            if attempt:
                self._wait(attempt - 1)
            try:
                r = self._http.get(url)
            except httpx.TransportError as exc:
                last, server_failed = f"{type(exc).__name__}: {exc}", False
                continue
            if r.status_code == 401:
                raise ApiAuthError(f"{self.url}: the server refused the API key (401) on {what}")
            try:
                body = r.json()
            except ValueError:
                body = None
            if r.status_code >= 500 or (r.status_code == 404 and is_transient_error(_error_of(body))):
                # a server error, or the platform's camera or controller not answering: try again
                last, server_failed = f"HTTP {r.status_code}: {_error_of(body) or r.text[:200]}", True
                continue
            if r.status_code != 200:
                raise ApiRequestError(r.status_code, f"{self.url}: {what} answered HTTP {r.status_code}: "
                                                     f"{_error_of(body) or r.text[:200]}")
            if not isinstance(body, dict):
                raise ApiFormatError(f"{self.url}: {what} answered something that is not a JSON object")
            return body
        if server_failed:
            raise ApiServerError(f"{self.url}: {what} failed after {self.retries + 1} attempts ({last})")
        raise ApiConnectionError(f"{self.url}: cannot reach the server: {what} failed after {self.retries + 1} "
                                 f"attempts ({last})")

    def _ws_call(self, message: dict):
        """Send one WebSocket request; the JSON answer, or ``(metadata, bytes)`` for a binary one."""
        from websockets.exceptions import ConnectionClosed

        action = message["action"]
        last, server_failed = "", False
        for attempt in range(self.retries + 1):
            if attempt:
                if action in _NOT_IDEMPOTENT:
                    break
                self._wait(attempt - 1)
                try:
                    self._drop_ws()
                    self._open_ws(required=True)
                except ApiConnectionError as exc:
                    last, server_failed = str(exc), False
                    continue
            try:
                self._ws.send(json.dumps(message))
                raw = self._ws.recv(timeout=self.timeout_s)
            except (ConnectionClosed, OSError, TimeoutError) as exc:
                last, server_failed = f"{type(exc).__name__}: {exc}", False
                self._drop_ws()  # a late answer must never be read as the next request's
                continue
            if isinstance(raw, bytes):
                return unpack_binary(raw)
            try:
                body = json.loads(raw)
            except ValueError:
                raise ApiFormatError(f"{self.url}: {action} answered text that is not JSON") from None
            if isinstance(body, dict) and body.get("error"):
                if is_transient_error(str(body["error"])):  # a server error, or a camera's hiccup: try again
                    last, server_failed = str(body["error"]), True
                    continue
                raise ApiRequestError(400, f"{self.url}: {action}: {body['error']}")
            return body
        error = ApiServerError if server_failed else ApiConnectionError
        raise error(f"{self.url}: {action} failed after {attempt + 1} attempts ({last})")

    # -- the platform's requests ------------------------------------------------------------------
    def state(self) -> tuple[dict, float]:
        """The robot's ``state`` object and its timestamp."""
        body = self._ws_call({"action": "getState"}) if self._ws else self._get(f"{self.base}/getState", "getState")
        if not isinstance(body, dict) or "state" not in body:
            raise ApiFormatError(f"{self.url}: getState answered without a 'state'")
        return body["state"], _time(body, "timestamp", "getState")

    def image(self, camera: str = "base") -> tuple[bytes, float]:
        """A camera's frame as JPEG bytes and its time; ``camera`` is ``base``, ``top`` or ``undistorted``."""
        route = {"base": "getImageBase", "top": "getImageTop", "undistorted": "getImageBaseUndistorted"}[camera]
        if self._ws and camera != "undistorted":
            out = self._ws_call({"action": route})
            if not isinstance(out, tuple):
                raise ApiFormatError(f"{self.url}: {route} answered JSON, not an image frame")
            meta, data = out
            return data, _time(meta, "time", route)
        return decode_image_payload(self._get(f"{self.base}/{route}", route), route)

    def move(self, x: float, y: float, z: float, rotation_deg: float, grip: float) -> float:
        """Move to normalised ``(x, y, z)``, ``rotation_deg`` and claw ``grip``; returns the server's time.

        Over the WebSocket this is one ``step``; over REST, the routes for what changed: opening the
        claw and lifting first, closing it and lowering last, so that a grasp closes where it arrives.
        """
        target = _Target(x, y, z, rotation_deg, grip)
        if self._ws:
            body = self._ws_call({"action": "step", "action_vector": [x, y, z, rotation_deg, grip]})
            self._last = target
            return _time(body, "time", "step")
        last = self._last
        changed = (lambda a, b: last is None or not math.isclose(a, b, rel_tol=0, abs_tol=1e-12))
        calls = []
        # plain decimals (never 1e-05) and whole degrees: what the platform's routes parse
        fx, fy, fz, fg = (f"{float(v):.9f}" for v in (x, y, z, grip))
        fr = str(int(round(float(rotation_deg))))
        if last is None or grip > last.grip and changed(grip, last.grip):
            calls.append(f"grip/{fg}")
        if last is None or z > last.z and changed(z, last.z):
            calls.append(f"up_down/{fz}")
        if last is None or changed(x, last.x) or changed(y, last.y):
            calls.append(f"gcode/{fx}/{fy}")
        if last is None or changed(rotation_deg, last.rotation):
            calls.append(f"rotate/{fr}")
        if last is not None and z < last.z and changed(z, last.z):
            calls.append(f"up_down/{fz}")
        if last is not None and grip < last.grip and changed(grip, last.grip):
            calls.append(f"grip/{fg}")
        t = math.nan
        for call in calls:
            t = _time(self._get(f"{self.base}/{call}", call.split("/")[0]), "time", call.split("/")[0])
        self._last = target
        return t

    def reset(self, episode: int | None = None) -> dict:
        """``env/reset``; ``episode`` asks ``gripflow serve`` for that episode (the platform ignores it)."""
        query = "" if episode is None else f"?episode={int(episode)}"
        self._last = None
        return self._get(f"{self.base}/env/reset{query}", "env/reset")

    def eval_start(self) -> dict:
        return self._get(f"{self.eval_base}/start", "eval/start")

    def eval_target(self) -> dict:
        return self._get(f"{self.eval_base}/target", "eval/target")

    def eval_status(self) -> dict:
        return self._get(f"{self.eval_base}/status", "eval/status")

    # -- gripflow's side routes -------------------------------------------------------------------
    def served_card(self) -> dict | None:
        """What ``gripflow serve`` serves (card, seed, episode), or None when the server is not gripflow's."""
        import httpx

        try:
            r = self._http.get(f"{self.side_base}/card")
        except httpx.TransportError as exc:
            raise ApiConnectionError(f"{self.url}: cannot reach the server ({type(exc).__name__}: {exc})") from None
        if r.status_code != 200:  # a gateway may refuse routes it does not know (401, 403, 404): not gripflow's
            return None
        try:
            body = r.json()
        except ValueError:
            return None
        return body if isinstance(body, dict) and "card" in body else None

    def truth(self) -> dict:
        """The simulator's truth now (``gripflow serve`` only): arrays by ``/sim/`` name, and the violation."""
        import numpy as np

        body = self._get(f"{self.side_base}/truth", "truth")
        try:
            arrays = {k: np.asarray(v, dtype=body["dtypes"][k]) for k, v in body["truth"].items()}
        except (KeyError, TypeError, ValueError) as exc:
            raise ApiFormatError(f"{self.url}: truth answered without typed arrays ({exc})") from None
        return {"arrays": arrays, "violation": str(body.get("violation", "")), "time": body.get("time")}


def _error_of(body) -> str:
    return str(body.get("error")) if isinstance(body, dict) and body.get("error") else ""


def _time(body, key: str, what: str) -> float:
    t = body.get(key) if isinstance(body, dict) else None
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
        raise ApiFormatError(f"{what}: expected a time in '{key}', got {t!r}")
    return float(t)
