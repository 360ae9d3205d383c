"""The CloudGripper API's wire format: state normalisation, image payloads, WebSocket binary frames."""

from __future__ import annotations

import base64
import math

import pytest

from gripflow.datasets import load_card
from gripflow.datasets.cloudgripper import (STATE_KEYS, Normaliser, decode_image_payload, encode_image_payload,
                                            lift_m, pack_binary, robot_base_url, unpack_binary)
from gripflow.datasets.frames import GripperState
from gripflow.errors import ApiFormatError


def test_state_round_trips_through_the_platforms_normalised_units():
    card = load_card("rope-standard")
    norm = Normaliser.from_card(card)
    g = GripperState(0.05, 0.12, 0.01, math.radians(30), 0.4)
    state = norm.state_json(g)
    assert tuple(state) == STATE_KEYS
    assert state["x_norm"] == pytest.approx(0.05 / 0.22) and state["y_norm"] == pytest.approx(0.12 / 0.16)
    assert state["z_norm"] == pytest.approx(0.5) and state["rotation"] == 30 and state["claw_norm"] == 0.4
    back = norm.state_from_json(state)
    assert (back.x_m, back.y_m, back.z_m, back.opening) == pytest.approx((0.05, 0.12, 0.01, 0.4), abs=1e-8)
    assert back.theta_rad == pytest.approx(math.radians(30))


def test_a_push_cards_lift_clears_its_object():
    card = load_card("push-cube")
    assert lift_m(card) == pytest.approx(card.push_object.height_m + 0.01)
    assert lift_m(load_card("rope-thin")) == load_card("rope-thin").gripper.lift_m


@pytest.mark.parametrize("state, key", [({"y_norm": 0, "z_norm": 0, "rotation": 0, "claw_norm": 0}, "x_norm"),
                                        ({"x_norm": "a", "y_norm": 0, "z_norm": 0, "rotation": 0, "claw_norm": 0},
                                         "x_norm"),
                                        ({"x_norm": 0, "y_norm": float("nan"), "z_norm": 0, "rotation": 0,
                                          "claw_norm": 0}, "y_norm")])
def test_a_bad_state_names_its_field(state, key):
    with pytest.raises(ApiFormatError, match=f"state.{key}"):
        Normaliser.from_card(load_card("rope-thin")).state_from_json(state)


def test_image_payload_is_base64_as_latin1_and_round_trips():
    jpeg = bytes(range(256)) * 3
    payload = encode_image_payload(jpeg, 12.5)
    assert base64.b64decode(payload["data"].encode("latin-1")) == jpeg
    assert decode_image_payload(payload) == (jpeg, 12.5)
    with pytest.raises(ApiFormatError, match="data: not base64"):
        decode_image_payload({"data": "@@@", "time": 1.0})
    with pytest.raises(ApiFormatError, match="time"):
        decode_image_payload({"data": payload["data"]})


def test_binary_frames_carry_a_length_prefixed_json_header():
    msg = pack_binary({"action": "getImageBase", "time": 3.0}, b"\xff\xd8jpeg")
    assert int.from_bytes(msg[:4], "big") == len(msg) - 4 - len(b"\xff\xd8jpeg")
    assert unpack_binary(msg) == ({"action": "getImageBase", "time": 3.0}, b"\xff\xd8jpeg")
    with pytest.raises(ApiFormatError, match="says"):
        unpack_binary(msg[:8])
    with pytest.raises(ApiFormatError, match="shorter"):
        unpack_binary(b"\x00\x01")
    with pytest.raises(ApiFormatError, match="not JSON"):
        unpack_binary(b"\x00\x00\x00\x02{x")


def test_robot_urls_put_the_robot_before_the_api_as_the_gateway_does():
    assert robot_base_url("https://h:8443/", "robot4") == "https://h:8443/robot4/api/v1.1/robot"
