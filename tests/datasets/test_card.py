import pytest

from gripflow.datasets import Card, card_digest, card_from_dict, card_to_dict, known_cards, load_card
from gripflow.errors import CardError, GripflowError


def test_shipped_cards_load():
    assert known_cards() == ["calibration", "grasp-primitives", "grasp-random-objects", "moving-primitives",
                             "moving-random-objects", "push-cube", "push-cylinder", "push-t", "rl-grasp-primitives", "rl-grasp-random-objects", "rope-standard", "rope-thick",
                             "rope-thin"]
    for name in known_cards():
        card = load_card(name)
        assert isinstance(card, Card) and card.name == name
        assert card.camera.width_px == 640 and card.camera.height_px == 480


def test_ropes_differ_in_thickness_and_stiffness_not_length():
    ropes = [load_card(f"rope-{n}").rope for n in ("thin", "standard", "thick")]
    radii = [r.radius_m for r in ropes]
    stiff = [r.bend_friction_nm for r in ropes]
    assert radii == sorted(radii) and len(set(radii)) == 3
    assert stiff == sorted(stiff) and len(set(stiff)) == 3
    lengths = [r.length_m for r in ropes]
    assert max(lengths) / min(lengths) < 1.1


def test_card_is_frozen():
    card = load_card("rope-thin")
    with pytest.raises(AttributeError):
        card.fps = 3


def test_overrides_as_mapping_and_strings():
    a = load_card("rope-thin", overrides={"episode.waypoints_max": 7, "episode.waypoints_min": 2})
    b = load_card("rope-thin", overrides=["episode.waypoints_max=7", "episode.waypoints_min=2"])
    assert a == b and a.episode.waypoints_max == 7


def test_every_problem_reported_at_once_with_file_and_field(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('extends = "rope-thin"\nfps = "fast"\n[rope]\nlinks = 2\nbogus = 1\n[camera]\ndistortion = [1, 2]\n')
    with pytest.raises(CardError) as info:
        load_card(path)
    msg = str(info.value)
    assert str(path) in msg
    assert len(info.value.problems) == 4
    for field in ("fps", "rope.links", "rope.bogus", "camera.distortion"):
        assert field in msg
    assert isinstance(info.value, GripflowError)


def test_impossible_values_caught_by_cross_checks(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('extends = "rope-thin"\n[camera]\nposition_m = [0.1, 0.1, 0.2]\n'
                    '[episode]\nwaypoints_min = 50\nwaypoints_max = 10\n')
    with pytest.raises(CardError) as info:
        load_card(path)
    assert any("under the plate" in p for p in info.value.problems)
    assert any("waypoints_min" in p for p in info.value.problems)


def test_unknown_card_lists_known_ones():
    with pytest.raises(CardError, match="known cards: calibration, grasp-primitives, grasp-random-objects, moving-primitives, "
                       "moving-random-objects, push-cube, push-cylinder, push-t, "
                       "rl-grasp-primitives, rl-grasp-random-objects, rope-standard, rope-thick, rope-thin"):
        load_card("rope-purple")


def test_user_card_extends_a_shipped_one(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('extends = "rope-thick"\ndescription = "mine"\n[rope]\ncolor_rgb = [10, 200, 10]\n')
    card = load_card(path)
    assert card.name == "mine" and card.rope.color_rgb == (10, 200, 10)
    assert card.rope.radius_m == load_card("rope-thick").rope.radius_m


def test_dict_round_trip_and_digest():
    card = load_card("rope-standard")
    again = card_from_dict(card_to_dict(card))
    assert again == card and card_digest(again) == card_digest(card)
    other = load_card("rope-standard", overrides={"rope.friction": 0.5})
    assert card_digest(other) != card_digest(card)


def test_not_toml_is_a_card_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("this is = = not toml")
    with pytest.raises(CardError, match="not valid TOML"):
        load_card(path)
