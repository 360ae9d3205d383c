"""The collection layout and the one episode finder."""

import pytest

from gripflow.datasets.layout import (MAX_EPISODES, episode_filename, episode_index_of, episode_path, find_episodes,
                                      is_collection)
from gripflow.errors import EpisodeError


def test_names_carry_six_digits():
    assert episode_filename(7) == "episodes/episode_000007.mcap"
    assert episode_index_of("episode_000007.mcap") == 7
    assert episode_index_of(episode_path("x", MAX_EPISODES - 1)) == MAX_EPISODES - 1
    for name in ("episode_7.mcap", "episode_000007.mcap.partial", "ep.mcap", "episode_0000007.mcap"):
        assert episode_index_of(name) is None


def test_finder_prefers_episodes_and_skips_partials(tmp_path):
    with pytest.raises(EpisodeError, match="no such file"):
        find_episodes(tmp_path / "missing")
    with pytest.raises(EpisodeError, match="holds no"):
        find_episodes(tmp_path)
    (tmp_path / "b.mcap").write_bytes(b"")
    (tmp_path / "a.mcap").write_bytes(b"")
    assert [p.name for p in find_episodes(tmp_path)] == ["a.mcap", "b.mcap"]
    assert not is_collection(tmp_path)
    (tmp_path / "episodes").mkdir()
    (tmp_path / "episodes" / "episode_000001.mcap").write_bytes(b"")
    (tmp_path / "episodes" / "episode_000002.mcap.partial").write_bytes(b"")
    assert [p.name for p in find_episodes(tmp_path)] == ["episode_000001.mcap"]
    assert is_collection(tmp_path)
    assert find_episodes(tmp_path / "a.mcap") == [tmp_path / "a.mcap"]
