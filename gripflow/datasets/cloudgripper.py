"""The CloudGripper platform's API as a wire format: routes, JSON shapes, units and binary frames.

The same module serves both sides: ``gripflow serve`` answers in these shapes and
``gripflow record`` reads them, from our server or from the real platform.

Routes (every one a GET, every one with an ``apiKey`` header)::

    /api/v1.1/robot/getState                 {"state": {...}, "timestamp": t}
    /api/v1.1/robot/moveUp|moveDown|moveLeft|moveRight
                                             {"move": "forward"|"backward"|"left"|"right", "time": t}   one step
    /api/v1.1/robot/gcode/<x>/<y>            {"gcode": "G00 X<x> Y<y>", "time": t}   normalised 0..1
    /api/v1.1/robot/grip/<0..1>              {"Pinch to ": "<v>", "time": t}   0 closed, 1 open
    /api/v1.1/robot/rotate/<deg>             {"Rotate to ": "<deg>", "time": t}
    /api/v1.1/robot/up_down/<0..1>           {"Up/Down to ": "<v>", "time": t}   0 down on the plate, 1 up
    /api/v1.1/robot/getImageBase | getImageBaseUndistorted | getImageTop
                                             {"data": base64 JPEG as a latin-1 string, "time": t}
    /api/v1.1/robot/getAllStates             {"data_top_camera", "time_top_camera", "data_base_camera",
                                              "time_base_camera", "state", "time_state"} (404 without a top camera)
    /api/v1.1/robot/env/reset                {"status": "success", "message": ...}
    /api/v1.1/eval/start | target | status
    /api/v1.1/robot/ws                       WebSocket: JSON requests {"action": ...}

The platform's gateway puts the robot's name in front (``/robot4/api/v1.1/robot/...``);
:func:`robot_base_url` builds that. A failed request answers ``{"error": "..."}`` with
a 4xx or 5xx status. Times are seconds since the epoch.

WebSocket images come back as one binary message: a 4-byte big-endian length, that
many bytes of JSON metadata, then the JPEG bytes (:func:`pack_binary`, :func:`unpack_binary`).

The state's position is normalised over the card's enclosure (``x_norm = 0`` at
``enclosure_x_m[0]``, 1 at its other end), ``z_norm`` over the gripper's lift
(``z_m / lift_m``), ``rotation`` in whole degrees and ``claw_norm`` is the opening.
"""

from __future__ import annotations

import base64
import json
import math
import struct
from dataclasses import dataclass

import numpy as np

from gripflow.datasets.frames import GripperState
from gripflow.errors import ApiFormatError

__all__ = ["API_PREFIX", "EVAL_PREFIX", "SIDE_PREFIX", "STATE_KEYS", "STEP_M", "WS_ACTIONS", "Normaliser", "as_float",
           "decode_image_payload", "encode_image_payload", "is_transient_error", "lift_m", "pack_binary",
           "polygon_json", "robot_base_url", "unpack_binary"]

#: the starts of the platform's answers when a camera or the controller failed to answer it (REST 404, or a
#: WebSocket ``error``): the hardware hiccuped, and the same request again may well succeed
TRANSIENT_ERRORS = ("Cannot read frame", "Failed to retrieve the robot's state", "server error")


def is_transient_error(message) -> bool:
    """Whether an ``{"error": message}`` answer says the robot's hardware (or the server) failed, not the request."""
    return isinstance(message, str) and message.startswith(TRANSIENT_ERRORS)

API_PREFIX = "/api/v1.1/robot"
EVAL_PREFIX = "/api/v1.1/eval"
#: gripflow's own side routes (simulator truth, the served card): never part of the platform's API
SIDE_PREFIX = "/gripflow/v1"
STATE_KEYS = ("x_norm", "y_norm", "z_norm", "rotation", "claw_norm", "z_current", "rotation_current", "claw_current")
#: the length of one moveUp / moveDown / moveLeft / moveRight step, metres
STEP_M = 0.01
WS_ACTIONS = ("getImageBase", "getImageTop", "getAllStates", "getState", "moveUp", "moveDown", "moveLeft",
              "moveRight", "gcode", "grip", "rotate", "upDown", "step", "calibrate")


def robot_base_url(url: str, robot: str) -> str:
    """``https://host:port/robot4/api/v1.1/robot`` from the server's address and a robot's name."""
    return f"{url.rstrip('/')}/{robot}{API_PREFIX}"


@dataclass(frozen=True)
class Normaliser:
    """The map between the platform's normalised state and the cell's metres and radians.

    Attributes
    ----------
    x_m, y_m : (2,) tuple of float
        The enclosure's extent along x and y, metres (``x_norm`` 0 and 1).
    lift_m : float
        The gripper's height at ``z_norm = 1``.
    """

    x_m: tuple[float, float]
    y_m: tuple[float, float]
    lift_m: float

    @classmethod
    def from_card(cls, card) -> Normaliser:
        ws = card.workspace
        return cls(tuple(ws.enclosure_x_m), tuple(ws.enclosure_y_m), lift_m(card))

    def to_norm(self, x_m: float, y_m: float) -> tuple[float, float]:
        return ((x_m - self.x_m[0]) / (self.x_m[1] - self.x_m[0]), (y_m - self.y_m[0]) / (self.y_m[1] - self.y_m[0]))

    def to_m(self, x_norm: float, y_norm: float) -> tuple[float, float]:
        return (self.x_m[0] + x_norm * (self.x_m[1] - self.x_m[0]), self.y_m[0] + y_norm * (self.y_m[1] - self.y_m[0]))

    def state_json(self, g: GripperState, *, claw_current: float = 0.0) -> dict:
        """The platform's ``state`` object for a gripper state."""
        xn, yn = self.to_norm(g.x_m, g.y_m)
        return {"x_norm": round(xn, 9), "y_norm": round(yn, 9), "z_norm": round(g.z_m / self.lift_m, 9),
                "rotation": int(round(math.degrees(g.theta_rad))) % 180, "claw_norm": round(g.opening, 9),
                "z_current": 0.0, "rotation_current": 0.0, "claw_current": float(claw_current)}

    def state_from_json(self, state: dict) -> GripperState:
        """A gripper state from the platform's ``state`` object.

        Raises
        ------
        ApiFormatError
            When a key is missing or not a finite number.
        """
        if not isinstance(state, dict):
            raise ApiFormatError(f"state: expected an object, got {type(state).__name__}")
        values = {}
        for key in ("x_norm", "y_norm", "z_norm", "rotation", "claw_norm"):
            v = state.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ApiFormatError(f"state.{key}: expected a finite number, got {v!r}")
            values[key] = float(v)
        x, y = self.to_m(values["x_norm"], values["y_norm"])
        return GripperState(x, y, values["z_norm"] * self.lift_m, math.radians(values["rotation"]) % math.pi,
                            values["claw_norm"])

    def action_vector(self, g: GripperState) -> list[float]:
        """The WebSocket ``step`` action vector [x, y, z, rotation, grip] that moves to ``g``.

        The rotation keeps its fraction of a degree: the platform rounds it to whole degrees,
        ``gripflow serve`` does not.
        """
        xn, yn = self.to_norm(g.x_m, g.y_m)
        return [xn, yn, g.z_m / self.lift_m, math.degrees(g.theta_rad), g.opening]


def lift_m(card) -> float:
    """The gripper's height at ``z_norm = 1``: its lift, or 1 cm over a push card's object if that is higher."""
    obj = getattr(card, "push_object", None)
    return float(max(card.gripper.lift_m, obj.height_m + 0.01) if obj is not None else card.gripper.lift_m)


def encode_image_payload(jpeg: bytes, t: float) -> dict:
    """The REST image response: ``{"data": base64 of the JPEG as a latin-1 string, "time": t}``."""
    return {"data": base64.b64encode(jpeg).decode("latin-1"), "time": t}


def decode_image_payload(payload: dict, what: str = "image") -> tuple[bytes, float]:
    """The JPEG bytes and time of a REST image response.

    Raises
    ------
    ApiFormatError
        When ``data`` or ``time`` is missing or ``data`` is not base64.
    """
    if not isinstance(payload, dict) or not isinstance(payload.get("data"), str):
        raise ApiFormatError(f"{what}: expected {{'data': base64 string, 'time': t}}, got keys "
                             f"{sorted(payload) if isinstance(payload, dict) else type(payload).__name__}")
    t = payload.get("time")
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
        raise ApiFormatError(f"{what}.time: expected a number of seconds, got {t!r}")
    try:
        data = base64.b64decode(payload["data"].encode("latin-1"), validate=True)
    except (ValueError, UnicodeEncodeError) as exc:
        raise ApiFormatError(f"{what}.data: not base64 ({exc})") from None
    return data, float(t)


def pack_binary(meta: dict, *parts: bytes) -> bytes:
    """One WebSocket binary message: 4-byte big-endian length, the JSON metadata, then the parts."""
    m = json.dumps(meta, separators=(",", ":")).encode()
    return struct.pack(">I", len(m)) + m + b"".join(parts)


def unpack_binary(message: bytes) -> tuple[dict, bytes]:
    """The metadata and the bytes after it of a WebSocket binary message.

    Raises
    ------
    ApiFormatError
        When the message is shorter than its length prefix says or its metadata is not a JSON object.

    Examples
    --------
    >>> unpack_binary(pack_binary({"action": "getImageBase", "time": 1.5}, b"jpeg"))
    ({'action': 'getImageBase', 'time': 1.5}, b'jpeg')
    """
    if len(message) < 4:
        raise ApiFormatError(f"binary frame of {len(message)} bytes: shorter than its 4-byte length prefix")
    (n,) = struct.unpack(">I", message[:4])
    if 4 + n > len(message):
        raise ApiFormatError(f"binary frame says {n} bytes of metadata but holds {len(message) - 4}")
    try:
        meta = json.loads(message[4:4 + n])
    except (ValueError, UnicodeDecodeError) as exc:
        raise ApiFormatError(f"binary frame metadata is not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ApiFormatError("binary frame metadata is not a JSON object")
    return meta, bytes(message[4 + n:])


def as_float(value, name: str, lo: float, hi: float) -> float:
    """A request's number, checked: finite and in ``[lo, hi]``.

    Raises
    ------
    ApiFormatError
        Naming the field and its range.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ApiFormatError(f"{name}: expected a number from {lo:g} to {hi:g}, got {value!r}") from None
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ApiFormatError(f"{name}: expected a number from {lo:g} to {hi:g}, got {value!r}")
    return v


def polygon_json(points_px: np.ndarray) -> dict:
    """The evaluation's target geometry: ``{"type": "polygon", "points": [{"x": u, "y": v}, ...]}``."""
    return {"type": "polygon", "points": [{"x": float(u), "y": float(v)} for u, v in np.asarray(points_px)]}
