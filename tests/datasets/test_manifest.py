"""The manifest: write then read, refusal of damaged ones, and checking a collection's files against it."""

import json
import shutil

import pytest

from gripflow.datasets.manifest import EpisodeEntry, Manifest, load_manifest, verify_collection, write_manifest
from gripflow.errors import CollectError


def test_write_then_read(tmp_path):
    m = Manifest("rope-thin", "abc", "rope", 3, (EpisodeEntry(1, 3, "episodes/episode_000001.mcap", 40, "ok", "", 24.0),
                                               EpisodeEntry(0, 3, "episodes/episode_000000.mcap", 41, "ok", "", 24.6)))
    write_manifest(tmp_path, m)
    back = load_manifest(tmp_path)
    assert back.card_name == "rope-thin" and [e.index for e in back.episodes] == [0, 1]
    assert back.by_index()[1] == m.episodes[0]
    assert load_manifest(tmp_path / "none") is None


def test_not_a_number_is_never_written(tmp_path):
    m = Manifest("c", "d", "rope", 0, (EpisodeEntry(0, 0, "e", 1, "ok", "", float("inf")),))
    with pytest.raises(ValueError):
        write_manifest(tmp_path, m)
    assert not (tmp_path / "manifest.json").exists()


@pytest.mark.parametrize("text", ["{", "[]", '{"format": "other"}', '{"format": "gripflow.collection/1"}',
                                  '{"format": "gripflow.collection/1", "card_name": 1, "card_digest": "d", '
                                  '"workcell": "rope", "seed": 0, "episodes": []}',
                                  '{"format": "gripflow.collection/1", "card_name": "c", "card_digest": "d", '
                                  '"workcell": "rope", "seed": 0, "episodes": [{"index": "0"}]}'])
def test_damaged_manifests_name_the_file(tmp_path, text):
    (tmp_path / "manifest.json").write_text(text)
    with pytest.raises(CollectError, match="manifest.json: not a readable gripflow manifest"):
        load_manifest(tmp_path)


def test_verify_names_missing_torn_foreign_and_unlisted_files(label_raw, tmp_path):
    root = tmp_path / "c"
    shutil.copytree(label_raw / "raw", root)
    m = load_manifest(root)
    assert verify_collection(root, m) == []
    eps = root / "episodes"
    (eps / "episode_000000.mcap").rename(tmp_path / "moved.mcap")
    data = (eps / "episode_000001.mcap").read_bytes()
    (eps / "episode_000001.mcap").write_bytes(data[: len(data) // 3])
    shutil.copyfile(tmp_path / "moved.mcap", eps / "episode_000005.mcap")
    problems = verify_collection(root, m)
    assert problems[0] == "episode 0: missing (episodes/episode_000000.mcap)"
    assert problems[1].startswith("episode 1: torn or unreadable")
    assert problems[2] == "episodes/episode_000005.mcap: not listed in manifest.json"
    shutil.copyfile(tmp_path / "moved.mcap", eps / "episode_000001.mcap")  # episode 0's file under episode 1's name
    assert "is an episode of card 'rope-thin'" in verify_collection(root, m)[1]
    assert "index 0, not of this collection" in verify_collection(root, m)[1]
    d = json.loads((root / "manifest.json").read_text())
    assert d["format"] == "gripflow.collection/1"
