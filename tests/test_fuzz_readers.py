"""Readers never crash on bad bytes: truncated, bit-flipped and foreign inputs give a GripflowError naming
the file, or read what is intact; never another exception, a hang, or partial output presented as whole.
"""

from __future__ import annotations

import itertools
import os
import shutil
import signal
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gripflow.errors import GripflowError

# a fixed set of examples in `make test`; GRIPFLOW_FUZZ_EXAMPLES=500 explores afresh
_EXAMPLES = int(os.environ.get("GRIPFLOW_FUZZ_EXAMPLES", "0"))
FUZZ = settings(max_examples=_EXAMPLES or 40, deadline=None, derandomize=not _EXAMPLES,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

_mutation = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0, exclude_max=True)),
    st.tuples(st.just("flip"), st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 7)),
                                        min_size=1, max_size=6)),
    st.tuples(st.just("foreign"), st.binary(max_size=512)),
    st.tuples(st.just("other format"), st.integers(0, 10 ** 6)),
)
_counter = itertools.count()


def _mutate(data: bytes, mutation, others: list[bytes]) -> bytes:
    kind, arg = mutation
    if kind == "truncate":
        return data[: int(len(data) * arg)]
    if kind == "flip":
        out = bytearray(data)
        for where, bit in arg:
            out[int(where * len(out))] ^= 1 << bit
        return bytes(out)
    if kind == "foreign":
        return arg
    return others[arg % len(others)]


@contextmanager
def _no_hang(seconds: int = 30):
    def alarm(signum, frame):
        raise AssertionError(f"the reader hung for {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _check(read, path: Path, named: Path | None = None) -> None:
    """``read()`` succeeds or raises a GripflowError whose message names ``named`` (default ``path``)."""
    with _no_hang():
        try:
            read()
        except GripflowError as exc:
            assert str(named or path) in str(exc), str(exc)


class _Samples(tuple):
    def __repr__(self) -> str:  # hypothesis prints its arguments: not the bytes
        return "samples"


@pytest.fixture(scope="module")
def samples(label_raw, label_dataset):
    """A real file of every format, and the bytes of each (to pass off as another format)."""
    from gripflow.datasets.card import card_to_dict, load_card

    files = {"episode": sorted((label_raw / "raw" / "episodes").glob("*.mcap"))[0],
             "manifest": label_raw / "raw" / "manifest.json", "calibration": label_raw / "calib.json",
             "card": Path(str(load_card.__globals__["_CARDS"] / "rope-thin.toml"))}
    assert card_to_dict(load_card(files["card"]))
    return _Samples((files, label_dataset[0], [f.read_bytes() for f in files.values()]))


def _target(tmp_path: Path, name: str) -> Path:
    d = tmp_path / f"case{next(_counter)}"
    d.mkdir()
    return d / name


def _fuzzed(samples, tmp_path: Path, kind: str, name: str, mutation, data: bytes | None = None) -> Path:
    """A fresh file ``name`` holding the sample of ``kind`` (or ``data``) after ``mutation``."""
    files, _, others = samples
    path = _target(tmp_path, name)
    path.write_bytes(_mutate(files[kind].read_bytes() if data is None else data, mutation, others))
    return path


@FUZZ
@given(mutation=_mutation)
def test_episode_reader(samples, tmp_path, mutation):
    from gripflow.datasets.episode_reader import open_episode

    path = _fuzzed(samples, tmp_path, "episode", "episode_000000.mcap", mutation)

    def read():
        with open_episode(path) as ep:
            frames = list(ep.frames())
            assert len(frames) == len(ep), "frames missing, yet the episode read as whole"

    _check(read, path)


@FUZZ
@given(mutation=_mutation)
def test_card_loader(samples, tmp_path, mutation):
    from gripflow.datasets.card import load_card

    text = samples[0]["card"].read_bytes().replace(b'extends = "_workcell"', b'extends = "rope-thin"')
    path = _fuzzed(samples, tmp_path, "card", "card.toml", mutation, text)
    _check(lambda: load_card(path), path)


@FUZZ
@given(mutation=_mutation)
def test_calibration_file(samples, tmp_path, mutation):
    from gripflow.labelers.calibration.lookup import load_calibration

    path = _fuzzed(samples, tmp_path, "calibration", "calib.json", mutation)

    def read():
        calib = load_calibration(path)
        calib.pixel_to_world([[320.0, 240.0]])
        calib.world_to_pixel([[0.1, 0.08]])

    _check(read, path)


@FUZZ
@given(mutation=_mutation)
def test_manifest(samples, tmp_path, mutation):
    from gripflow.datasets.manifest import MANIFEST_NAME, load_manifest

    path = _fuzzed(samples, tmp_path, "manifest", MANIFEST_NAME, mutation)
    _check(lambda: load_manifest(path.parent), path)


_DATASET_FILES = ["meta/info.json", "meta/episodes/chunk-000/file-000.parquet", "data/chunk-000/file-000.parquet",
                  "meta/tasks.parquet", "videos/observation.images.base/chunk-000/file-000.mp4"]


@settings(FUZZ, max_examples=_EXAMPLES or 60)
@given(which=st.sampled_from(_DATASET_FILES), mutation=_mutation)
def test_lerobot_reader(samples, tmp_path, which, mutation):
    from gripflow.loaders import iter_episodes

    _, dataset, others = samples
    root = _target(tmp_path, "ds")
    shutil.copytree(dataset, root)
    path = root / which
    path.write_bytes(_mutate(path.read_bytes(), mutation, others))

    def read():
        for ep in iter_episodes(root, images=True):
            n = sum(1 for _ in ep.images())
            assert n == ep.length

    _check(read, path, named=root)
